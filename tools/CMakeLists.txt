# SPDX-License-Identifier: BSD-3-Clause
# Tools are argument parsing, progress and exit codes over the libraries. Those that run the network link the
# inference library (no LibTorch); only pcl_hfl_train links the training library and so LibTorch.
set(PCL_HFL_MODEL_TOOLS pcl_hfl_describe pcl_hfl_train pcl_hfl_bench pcl_hfl_loops)

# Compiled once for all tools (not installed).
add_library(pcl_hfl_tool_support STATIC tool_common.cpp progress.cpp)
target_include_directories(pcl_hfl_tool_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pcl_hfl_tool_support PUBLIC pcl_hfl::core Boost::program_options)
add_library(pcl_hfl_model_tool_support STATIC model_tool_options.cpp)
target_link_libraries(pcl_hfl_model_tool_support PUBLIC pcl_hfl_tool_support pcl_hfl::inference)

# The tools that describe clouds allocate through jemalloc (its options: model_tool_options.cpp): the forward's
# per-call buffers ran 4-7 % faster than with glibc's malloc at a lower peak (docs/benchmarks.md). Not pcl_hfl_train:
# with these options its peak grew from 543 to 918 MB. Not under the sanitizers, which bring their own allocator; the
# libraries never choose the allocator of a program that links them.
set(PCL_HFL_JEMALLOC_TOOLS pcl_hfl_describe pcl_hfl_bench)

file(GLOB PCL_HFL_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pcl_hfl_*.cpp)
foreach(src ${PCL_HFL_TOOL_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name STREQUAL pcl_hfl_train AND NOT PCL_HFL_BUILD_TRAINING)
    continue()
  endif()
  add_executable(${name} ${src})
  # Beside the libraries in the build tree, as documented (build/pcl_hfl_describe ...).
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
  if(name IN_LIST PCL_HFL_MODEL_TOOLS)
    # jemalloc first, and kept although nothing calls it by name: it replaces malloc for the whole process.
    if(PCL_HFL_JEMALLOC_LIBRARY AND name IN_LIST PCL_HFL_JEMALLOC_TOOLS)
      target_link_libraries(${name} PRIVATE -Wl,--no-as-needed ${PCL_HFL_JEMALLOC_LIBRARY} -Wl,--as-needed)
    endif()
    target_link_libraries(${name} PRIVATE pcl_hfl_model_tool_support)
    if(name STREQUAL pcl_hfl_train)
      target_link_libraries(${name} PRIVATE pcl_hfl::training)
    endif()
  elseif(name STREQUAL pcl_hfl_simulate)
    target_link_libraries(${name} PRIVATE pcl_hfl_tool_support pcl_hfl::simulation)
  elseif(name STREQUAL pcl_hfl_dataset)
    target_link_libraries(${name} PRIVATE pcl_hfl_tool_support pcl_hfl::bags)
  else()
    target_link_libraries(${name} PRIVATE pcl_hfl_tool_support)
  endif()
  install(TARGETS ${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endforeach()
