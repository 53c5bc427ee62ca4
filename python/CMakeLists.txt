# SPDX-License-Identifier: BSD-3-Clause
# The Python package pcl_hfl: the extension _pcl_hfl (pybind11, over the inference library: no LibTorch) and the
# package's Python files. In the build tree it is assembled in <build>/python/pcl_hfl (PYTHONPATH=<build>/python);
# installed into PCL_HFL_PYTHON_INSTALL_DIR under the prefix, or, for pip (setup.py sets PCL_HFL_PYTHON_BUNDLE), as
# a package that carries the libraries and the default model inside it.
option(PCL_HFL_PYTHON_BUNDLE "Install the Python package as a self-contained tree: <dir>/pcl_hfl/{lib,share} (pip)" OFF)

# Where the interpreter looks for packages under the prefix: Debian's python3 reads <prefix>/lib/python3/dist-packages
# for /usr and lib/python3.X/dist-packages for other prefixes (/usr/local); elsewhere the posix_prefix scheme.
execute_process(
  COMMAND ${Python_EXECUTABLE} -c "import sys, sysconfig
prefix = sys.argv[1]
if 'deb_system' in sysconfig.get_scheme_names():
    rel = 'lib/python3/dist-packages' if prefix == '/usr' else 'lib/python%d.%d/dist-packages' % sys.version_info[:2]
else:
    rel = sysconfig.get_path('platlib', 'posix_prefix', vars={'base': prefix, 'platbase': prefix})[len(prefix) + 1:]
print(rel, end='')" ${CMAKE_INSTALL_PREFIX}
  OUTPUT_VARIABLE PCL_HFL_PYTHON_DEFAULT_DIR RESULT_VARIABLE python_rc)
if(NOT python_rc EQUAL 0)
  message(FATAL_ERROR "pcl_hfl: ${Python_EXECUTABLE} cannot tell its package directory")
endif()
set(PCL_HFL_PYTHON_INSTALL_DIR ${PCL_HFL_PYTHON_DEFAULT_DIR} CACHE STRING
    "Where the Python package pcl_hfl is installed, relative to the prefix")

file(GLOB PCL_HFL_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no link-time optimisation (minutes on two cores, for a layer that only converts arguments).
pybind11_add_module(pcl_hfl_python MODULE NO_EXTRAS ${PCL_HFL_PYTHON_SOURCES})
set(PCL_HFL_PYTHON_BUILD_DIR ${PROJECT_BINARY_DIR}/python/pcl_hfl)
set_target_properties(pcl_hfl_python PROPERTIES OUTPUT_NAME _pcl_hfl LIBRARY_OUTPUT_DIRECTORY ${PCL_HFL_PYTHON_BUILD_DIR})
target_compile_options(pcl_hfl_python PRIVATE -Wall -Wextra -Wno-unused-parameter)
# The inference library only: never pcl_hfl_training (LibTorch would add ~1 s to every import).
target_link_libraries(pcl_hfl_python PRIVATE pcl_hfl_inference)

file(GLOB PCL_HFL_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pcl_hfl/*.py
     ${CMAKE_CURRENT_SOURCE_DIR}/pcl_hfl/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/pcl_hfl/py.typed)
add_custom_command(TARGET pcl_hfl_python POST_BUILD
                   COMMAND ${CMAKE_COMMAND} -E copy_if_different ${PCL_HFL_PYTHON_FILES} ${PCL_HFL_PYTHON_BUILD_DIR}
                   COMMENT "Assembling the Python package in ${PCL_HFL_PYTHON_BUILD_DIR}")

set(dest ${PCL_HFL_PYTHON_INSTALL_DIR}/pcl_hfl)
if(PCL_HFL_PYTHON_BUNDLE)
  # A prefix of its own inside the package: the libraries in pcl_hfl/lib (their RPATH $ORIGIN/../lib finds each
  # other), the models in pcl_hfl/share/pcl_hfl/models, where the core library looks beside itself (data_files.h).
  set_target_properties(pcl_hfl_python PROPERTIES INSTALL_RPATH "$ORIGIN/lib")
  install(TARGETS pcl_hfl_core pcl_hfl_inference LIBRARY DESTINATION ${dest}/lib NAMELINK_SKIP COMPONENT python)
  # Every preset and the weights the shipped ones come with (default, crossview).
  file(GLOB preset_files ${PROJECT_SOURCE_DIR}/models/*.cfg ${PROJECT_SOURCE_DIR}/models/*.pth)
  install(FILES ${preset_files} DESTINATION ${dest}/share/pcl_hfl/models COMPONENT python)
else()
  file(RELATIVE_PATH to_libdir ${CMAKE_INSTALL_PREFIX}/${dest} ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR})
  set_target_properties(pcl_hfl_python PROPERTIES INSTALL_RPATH "$ORIGIN/${to_libdir}")
endif()
install(TARGETS pcl_hfl_python LIBRARY DESTINATION ${dest} COMPONENT python)
install(FILES ${PCL_HFL_PYTHON_FILES} DESTINATION ${dest} COMPONENT python)

if(PCL_HFL_BUILD_TESTS)
  # The pytest suite (python/tests) against the build tree's package and tools; skips what needs ../shared when it
  # is absent. Not in parallel with the others: it runs the describe tool and a two-worker Dask cluster.
  add_test(NAME python_package
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_package PROPERTIES
                       ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;PCL_HFL_BIN=${PROJECT_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
                       TIMEOUT 600)
endif()
