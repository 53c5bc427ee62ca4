# SPDX-License-Identifier: BSD-3-Clause
# The example programs a PCL user copies: describe_pcd (the PCL estimator on one .pcd) and map_and_query (the
# place-recognition facade building a map and querying it). Each links the umbrella target (core + inference) and
# PCL's io component for pcl::io::loadPCDFile, which the library itself does not link. Not installed.
foreach(example describe_pcd map_and_query)
  add_executable(${example} ${example}.cpp)
  target_link_libraries(${example} PRIVATE pcl_hfl::pcl_hfl pcl_io)
  target_compile_options(${example} PRIVATE -Wall -Wextra -Wno-unused-parameter)
endforeach()

# The tests run them on clouds written at test time by make_example_clouds.cmake (deterministic formulas, no data
# files); the default model is found in the source tree's models/ (src/data_files.cpp). run_example.cmake checks
# the exit status, PASS_REGULAR_EXPRESSION what was printed.
set(clouds ${CMAKE_CURRENT_BINARY_DIR}/clouds)
set(run ${CMAKE_COMMAND} -P ${CMAKE_CURRENT_SOURCE_DIR}/run_example.cmake --)
add_test(NAME example_clouds
         COMMAND ${CMAKE_COMMAND} -DOUTPUT_DIR=${clouds} -P ${CMAKE_CURRENT_SOURCE_DIR}/make_example_clouds.cmake)
set_tests_properties(example_clouds PROPERTIES FIXTURES_SETUP example_clouds)

# Exit 0 and an L2-normalized descriptor.
add_test(NAME example_describe_pcd COMMAND ${run} $<TARGET_FILE:describe_pcd> ${clouds}/bowl.pcd)
set_tests_properties(example_describe_pcd PROPERTIES PASS_REGULAR_EXPRESSION "norm: (1\\.0000|0\\.9999)")

# No argument: the usage, exit 2.
add_test(NAME example_describe_pcd_usage
         COMMAND ${CMAKE_COMMAND} -DEXPECTED_EXIT=2 -P ${CMAKE_CURRENT_SOURCE_DIR}/run_example.cmake --
                 $<TARGET_FILE:describe_pcd>)
set_tests_properties(example_describe_pcd_usage PROPERTIES PASS_REGULAR_EXPRESSION "usage: ")

# Three scans in the map, the noisy saddle as the query: its best match is the saddle (id 1); the map is saved.
add_test(NAME example_map_and_query
         COMMAND ${run} $<TARGET_FILE:map_and_query> --save ${CMAKE_CURRENT_BINARY_DIR}/example_map
                 ${clouds}/bowl.pcd ${clouds}/saddle.pcd ${clouds}/ridges.pcd ${clouds}/saddle_noisy.pcd)
set_tests_properties(example_map_and_query PROPERTIES
                     PASS_REGULAR_EXPRESSION "best match: id 1 .*map of 3 scans saved")

set_tests_properties(example_describe_pcd example_describe_pcd_usage example_map_and_query PROPERTIES
                     FIXTURES_REQUIRED example_clouds ENVIRONMENT OMP_NUM_THREADS=2 TIMEOUT 300)
