# SPDX-License-Identifier: BSD-3-Clause
cmake_minimum_required(VERSION 3.16)
# C is needed: PCL's VTK/MPI targets require the C language to be enabled.
project(pcl_hfl VERSION 0.2.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PCL_HFL_BUILD_TESTS "Build the GoogleTest suites" ON)
option(PCL_HFL_BUILD_TOOLS "Build the pcl_hfl_* command line tools" ON)
option(PCL_HFL_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(PCL_HFL_BUILD_EXAMPLES "Build the example programs (examples/)" ON)
option(PCL_HFL_BUILD_FUZZERS "Build the libFuzzer targets of every reader (clang; a build of its own: fuzz/)" OFF)
# Off: everything but training (pcl_hfl_train, the trainer, the LibTorch reference of the forward), on a machine
# without libtorch-dev.
option(PCL_HFL_BUILD_TRAINING "Build the training library and pcl_hfl_train (needs LibTorch)" ON)
set(PCL_HFL_SANITIZE "" CACHE STRING "Build everything with these sanitizers, e.g. address,undefined (scripts/sanitize.sh)")
if(PCL_HFL_SANITIZE)
  add_compile_options(-fsanitize=${PCL_HFL_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${PCL_HFL_SANITIZE})
  # Eigen stops trusting malloc's alignment under AddressSanitizer and stores an offset before each block, while the
  # uninstrumented PCL allocates with plain malloc: a cloud allocated in libpcl_io and freed here reads 8 bytes before
  # its block (ASan: heap-buffer-overflow in handmade_aligned_free). glibc's malloc is 16-byte aligned on x86-64,
  # which is all Eigen needs without AVX, so keep PCL's choice.
  if(PCL_HFL_SANITIZE MATCHES "address")
    add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  endif()
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
# Installed tools and libraries find their libraries relative to themselves.
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")

find_package(PCL 1.13 REQUIRED COMPONENTS common io kdtree search filters registration)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
if(PCL_HFL_BUILD_TRAINING)
  find_package(Torch REQUIRED)
endif()
find_package(Boost REQUIRED COMPONENTS program_options)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# Exact descriptor search multiplies float32 matrices through the system BLAS (OpenBLAS on Debian), loaded on its
# first use (src/threading.cpp): describing processes never start OpenBLAS's spinning thread pool.
find_package(BLAS REQUIRED)
# FLANN's headers (through PCL's kd-tree templates) call LZ4; PCL's own targets do not carry it.
find_library(PCL_HFL_LZ4_LIBRARY NAMES lz4 REQUIRED)
# Weights digests (src/io/digest.cpp): XXH3 hashes a 140 MB weights file in tens of milliseconds.
find_package(PkgConfig REQUIRED)
# The allocator of the tools that describe clouds (tools/CMakeLists.txt); the sanitizers bring their own.
if(NOT PCL_HFL_SANITIZE)
  find_library(PCL_HFL_JEMALLOC_LIBRARY NAMES jemalloc REQUIRED)
endif()
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
# CRC-32 of zip records, .desc files and indexes (src/io/descriptor_file_codec.h): libdeflate's carry-less-multiply
# CRC is ~3x zlib 1.2's here. Already in every process (libtiff, under PCL's VTK, depends on it).
pkg_check_modules(LIBDEFLATE REQUIRED IMPORTED_TARGET libdeflate)
# The inference forward's products (src/model/inference_kernels.cpp): oneDNN's sgemm and bf16 GEMM (libdnnl2, also
# what LibTorch ships). Found directly: its CMake package asks for OpenCL, which the CPU build never uses.
find_path(PCL_HFL_DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.h REQUIRED)
find_library(PCL_HFL_DNNL_LIBRARY NAMES dnnl REQUIRED)
# The lidar simulator's ray tracer (src/simulation): a real BVH with packet traversal instead of our own.
find_package(embree 3.13 REQUIRED)
# The faiss search mode (src/retrieval/faiss_structure.cpp): IVF-PQ with OPQ, HNSW and on-disk inverted lists from
# Debian's libfaiss-dev (a static archive). Its BLAS/LAPACK calls go to the system's libraries loaded on first use
# (src/retrieval/faiss_lapack.cpp) instead of FAISS's CMake target, which would link them into every process.
find_path(PCL_HFL_FAISS_INCLUDE_DIR faiss/index_factory.h REQUIRED)
find_library(PCL_HFL_FAISS_LIBRARY NAMES libfaiss.a faiss REQUIRED)

# Four libraries, one folder of src/ (mirrored in include/pcl_hfl/) per concept:
#  core       - point types, PCD/descriptor/index files, filters, octree, retrieval, evaluation, datasets,
#               verification, visualization (the PNG canvas and charts); no libpcl_io (PCD files have a decoder of
#               their own: libpcl_io loads ~40 VTK libraries), so retrieval-only programs and the tools that never
#               run the network start in milliseconds;
#  inference  - the network's structure and weights as arrays, its forward on our kernels over oneDNN, the PCL
#               feature estimators and the place-recognition facade: no LibTorch, so describing starts in milliseconds;
#  training   - the same network as LibTorch autograd modules (built from the inference library's structure), the
#               trainer and its checkpoints: only pcl_hfl_train and the tests that hold both forwards equal load it;
#  simulation - procedural worlds and lidar scanners over Embree (only the simulator pays for Embree and TBB).
set(PCL_HFL_CORE_FOLDERS io filters octree retrieval evaluation datasets verification visualization)
set(PCL_HFL_CORE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/point_types.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/threading.cpp
                         ${CMAKE_CURRENT_SOURCE_DIR}/src/memory.cpp
                         ${CMAKE_CURRENT_SOURCE_DIR}/src/data_files.cpp)
foreach(folder ${PCL_HFL_CORE_FOLDERS})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${folder}/*.cpp)
  list(APPEND PCL_HFL_CORE_SOURCES ${sources})
endforeach()
file(GLOB PCL_HFL_INFERENCE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/model/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/features/*.cpp)
list(APPEND PCL_HFL_INFERENCE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/place_recognizer.cpp)
file(GLOB PCL_HFL_TRAINING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/training/*.cpp)

add_library(pcl_hfl_core SHARED ${PCL_HFL_CORE_SOURCES})
add_library(pcl_hfl::core ALIAS pcl_hfl_core)
set_target_properties(pcl_hfl_core PROPERTIES EXPORT_NAME core)
target_include_directories(pcl_hfl_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_include_directories(pcl_hfl_core SYSTEM PUBLIC ${PCL_INCLUDE_DIRS})
target_compile_definitions(pcl_hfl_core PUBLIC ${PCL_DEFINITIONS}
  PRIVATE PCL_HFL_DATA_DIR_BUILD="${CMAKE_CURRENT_SOURCE_DIR}"
          PCL_HFL_DATA_DIR_INSTALL="${CMAKE_INSTALL_FULL_DATADIR}/pcl_hfl")
target_link_libraries(pcl_hfl_core
  PUBLIC pcl_common pcl_kdtree pcl_search pcl_filters pcl_registration Eigen3::Eigen OpenMP::OpenMP_CXX
         ${PCL_HFL_LZ4_LIBRARY}
  PRIVATE ZLIB::ZLIB nlohmann_json::nlohmann_json PkgConfig::XXHASH PkgConfig::LIBDEFLATE ${PCL_HFL_FAISS_LIBRARY}
          ${CMAKE_DL_LIBS})
target_include_directories(pcl_hfl_core SYSTEM PRIVATE ${PCL_HFL_FAISS_INCLUDE_DIR})
# FAISS stays an implementation detail: its symbols are not exported from the core library.
target_link_options(pcl_hfl_core PRIVATE -Wl,--exclude-libs,libfaiss.a)

file(GLOB PCL_HFL_SIMULATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/simulation/*.cpp)
add_library(pcl_hfl_simulation SHARED ${PCL_HFL_SIMULATION_SOURCES})
add_library(pcl_hfl::simulation ALIAS pcl_hfl_simulation)
set_target_properties(pcl_hfl_simulation PROPERTIES EXPORT_NAME simulation)
target_include_directories(pcl_hfl_simulation PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(pcl_hfl_simulation PUBLIC pcl_hfl_core PRIVATE embree pcl_io nlohmann_json::nlohmann_json)

# ROS recordings (src/bags, pcl_hfl::bags): ROS 2 bags (.db3) through SQLite, ROS 1 bags (.bag) through Debian's
# rosbag_storage (librosbag-storage-dev) where it is found. A library of its own, linked only by pcl_hfl_dataset and
# its tests: rosbag_storage loads ~20 libraries (libpython among them, through rospack) no other program needs.
find_package(SQLite3 REQUIRED)
find_library(PCL_HFL_ROSBAG_STORAGE_LIBRARY NAMES rosbag_storage)
# rosbag/bag.h includes pluginlib, class_loader, rcutils, rcpputils and ament_index_cpp headers, which Debian installs
# one folder deeper (/usr/include/<package>/<package>/, the ament layout) than catkin's did: found one by one, as
# rosbag_storage's catkin CMake package and its pkg-config file (which requires a pluginlib.pc Debian lacks) cannot.
set(PCL_HFL_ROSBAG_HEADERS rosbag/bag.h console_bridge/console.h pluginlib/class_loader.hpp
    class_loader/multi_library_class_loader.hpp rcutils/types.h rcpputils/shared_library.hpp
    ament_index_cpp/get_package_prefix.hpp)
set(PCL_HFL_ROSBAG_INCLUDE_DIRS "")
set(PCL_HFL_ROSBAG_FOUND ${PCL_HFL_ROSBAG_STORAGE_LIBRARY})
foreach(header ${PCL_HFL_ROSBAG_HEADERS})
  string(REGEX REPLACE "/.*" "" package ${header})
  string(MAKE_C_IDENTIFIER ${package} id)
  find_path(PCL_HFL_ROSBAG_INCLUDE_${id} ${header} PATH_SUFFIXES ${package})
  if(PCL_HFL_ROSBAG_INCLUDE_${id})
    list(APPEND PCL_HFL_ROSBAG_INCLUDE_DIRS ${PCL_HFL_ROSBAG_INCLUDE_${id}})
  else()
    set(PCL_HFL_ROSBAG_FOUND FALSE)
  endif()
endforeach()
foreach(lib rostime cpp_common roscpp_serialization console_bridge)
  find_library(PCL_HFL_ROSBAG_${lib}_LIBRARY NAMES ${lib})
  if(NOT PCL_HFL_ROSBAG_${lib}_LIBRARY)
    set(PCL_HFL_ROSBAG_FOUND FALSE)
  endif()
endforeach()
if(PCL_HFL_ROSBAG_FOUND)
  set(PCL_HFL_ROSBAG_DEFAULT ON)
else()
  set(PCL_HFL_ROSBAG_DEFAULT OFF)
endif()
option(PCL_HFL_WITH_ROSBAG "Read ROS 1 .bag files through rosbag_storage (librosbag-storage-dev)" ${PCL_HFL_ROSBAG_DEFAULT})
if(PCL_HFL_WITH_ROSBAG AND NOT PCL_HFL_ROSBAG_FOUND)
  message(FATAL_ERROR "PCL_HFL_WITH_ROSBAG needs librosbag-storage-dev (scripts/install_deps.sh), or -DPCL_HFL_WITH_ROSBAG=OFF")
endif()
message(STATUS "pcl_hfl: ROS 1 bags ${PCL_HFL_WITH_ROSBAG} (PCL_HFL_WITH_ROSBAG), ROS 2 bags through SQLite ${SQLite3_VERSION}")
file(GLOB PCL_HFL_BAGS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/bags/*.cpp)
add_library(pcl_hfl_bags SHARED ${PCL_HFL_BAGS_SOURCES})
add_library(pcl_hfl::bags ALIAS pcl_hfl_bags)
set_target_properties(pcl_hfl_bags PROPERTIES EXPORT_NAME bags)
target_include_directories(pcl_hfl_bags PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(pcl_hfl_bags PUBLIC pcl_hfl_core PRIVATE SQLite::SQLite3)
if(PCL_HFL_WITH_ROSBAG)
  target_compile_definitions(pcl_hfl_bags PRIVATE PCL_HFL_WITH_ROSBAG)
  target_include_directories(pcl_hfl_bags SYSTEM PRIVATE ${PCL_HFL_ROSBAG_INCLUDE_DIRS})
  target_link_libraries(pcl_hfl_bags PRIVATE ${PCL_HFL_ROSBAG_STORAGE_LIBRARY} ${PCL_HFL_ROSBAG_roscpp_serialization_LIBRARY}
                        ${PCL_HFL_ROSBAG_rostime_LIBRARY} ${PCL_HFL_ROSBAG_cpp_common_LIBRARY}
                        ${PCL_HFL_ROSBAG_console_bridge_LIBRARY})
endif()

add_library(pcl_hfl_inference SHARED ${PCL_HFL_INFERENCE_SOURCES})
add_library(pcl_hfl::inference ALIAS pcl_hfl_inference)
set_target_properties(pcl_hfl_inference PROPERTIES EXPORT_NAME inference)
target_include_directories(pcl_hfl_inference PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_include_directories(pcl_hfl_inference SYSTEM PRIVATE ${PCL_HFL_DNNL_INCLUDE_DIR})
target_link_libraries(pcl_hfl_inference PUBLIC pcl_hfl_core
                      PRIVATE nlohmann_json::nlohmann_json ${PCL_HFL_DNNL_LIBRARY})
set(PCL_HFL_LIBRARIES pcl_hfl_core pcl_hfl_inference pcl_hfl_simulation pcl_hfl_bags)

if(PCL_HFL_BUILD_TRAINING)
  add_library(pcl_hfl_training SHARED ${PCL_HFL_TRAINING_SOURCES})
  add_library(pcl_hfl::training ALIAS pcl_hfl_training)
  set_target_properties(pcl_hfl_training PROPERTIES EXPORT_NAME training)
  target_include_directories(pcl_hfl_training PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  # LibTorch stays private: public headers never include it, so consumers need no LibTorch CMake.
  target_link_libraries(pcl_hfl_training PUBLIC pcl_hfl_inference
                        PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
  list(APPEND PCL_HFL_LIBRARIES pcl_hfl_training)
endif()

# The umbrella: what a PCL application needs to describe, index and query.
add_library(pcl_hfl INTERFACE)
add_library(pcl_hfl::pcl_hfl ALIAS pcl_hfl)
target_link_libraries(pcl_hfl INTERFACE pcl_hfl_core pcl_hfl_inference)

foreach(lib ${PCL_HFL_LIBRARIES})
  target_compile_options(${lib} PRIVATE -Wall -Wextra -Wno-unused-parameter)
  set_target_properties(${lib} PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
endforeach()

if(PCL_HFL_BUILD_TOOLS)
  add_subdirectory(tools)
endif()

if(PCL_HFL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

# The example programs, built and run by the tests (examples/CMakeLists.txt).
if(PCL_HFL_BUILD_EXAMPLES AND PCL_HFL_BUILD_TESTS)
  add_subdirectory(examples)
endif()

if(PCL_HFL_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

if(PCL_HFL_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# The Python package (python/, `import pcl_hfl`): on where pybind11 is found (Debian's python3-pybind11), so CI
# builds and tests it. Debian's interpreter by default: its python3-numpy / -pytest / -distributed are what the
# package and its tests use, which a python3 earlier on PATH (pyenv's) may lack; -DPython_EXECUTABLE=... for another.
if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
option(PCL_HFL_BUILD_PYTHON "Build the Python package pcl_hfl (python/; needs python3-pybind11)" ${pybind11_FOUND})
if(PCL_HFL_BUILD_PYTHON)
  if(NOT pybind11_FOUND)
    message(FATAL_ERROR "PCL_HFL_BUILD_PYTHON needs pybind11 (python3-pybind11, scripts/install_deps.sh), or -DPCL_HFL_BUILD_PYTHON=OFF")
  endif()
  add_subdirectory(python)
endif()
message(STATUS "pcl_hfl: Python package ${PCL_HFL_BUILD_PYTHON} (PCL_HFL_BUILD_PYTHON), ${Python_EXECUTABLE}")

# ---- install + package ----
install(TARGETS ${PCL_HFL_LIBRARIES} pcl_hfl EXPORT pcl_hflTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/pcl_hfl DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pcl_hfl/models)
install(DIRECTORY share/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pcl_hfl/share PATTERN "cmake" EXCLUDE PATTERN "scripts" EXCLUDE)
install(DIRECTORY share/scripts/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pcl_hfl/scripts USE_SOURCE_PERMISSIONS)
install(EXPORT pcl_hflTargets NAMESPACE pcl_hfl:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl)
configure_package_config_file(share/cmake/pcl_hflConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl
  PATH_VARS CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl)
