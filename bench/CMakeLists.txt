# SPDX-License-Identifier: BSD-3-Clause
# Benchmarks print figures; they never run as tests. All of them measure the core library.
file(GLOB PCL_HFL_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${PCL_HFL_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  if(name STREQUAL bench_simulation)
    target_link_libraries(${name} PRIVATE pcl_hfl::simulation)
  else()
    target_link_libraries(${name} PRIVATE pcl_hfl::core pcl_io)
  endif()
endforeach()
