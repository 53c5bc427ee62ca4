# SPDX-License-Identifier: BSD-3-Clause
find_package(GTest REQUIRED)
# ../shared (fixtures, real data) sits beside the checkout; tests skip with a message when it is absent.
get_filename_component(PCL_HFL_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
# Suites of the training library (LibTorch): built only with PCL_HFL_BUILD_TRAINING. Those of the inference library
# link no LibTorch, and every other suite links only the core, which proves neither needs it.
set(PCL_HFL_TRAINING_TESTS test_checkpoint test_model_parity test_model_state_dict test_training_data
    test_training_loss test_training_step)
set(PCL_HFL_INFERENCE_TESTS test_features test_inference_parity test_model_config test_place_recognizer)
# test_bags writes ROS 1 bags through python3-rosbag: with the first python3 that imports it (Debian's /usr/bin/python3
# where another python3 comes first on PATH); without one those tests skip and say why.
find_program(PCL_HFL_PYTHON3 python3)
set(PCL_HFL_ROS_PYTHON "")
foreach(python ${PCL_HFL_PYTHON3} /usr/bin/python3)
  if(NOT PCL_HFL_ROS_PYTHON AND EXISTS ${python})
    execute_process(COMMAND ${python} -c "import rosbag, sensor_msgs.msg, nav_msgs.msg, tf2_msgs.msg, geometry_msgs.msg"
                    RESULT_VARIABLE rosbag_missing OUTPUT_QUIET ERROR_QUIET)
    if(rosbag_missing EQUAL 0)
      set(PCL_HFL_ROS_PYTHON ${python})
    endif()
  endif()
endforeach()
file(GLOB PCL_HFL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_library(pcl_hfl_gtest_main STATIC gtest_main.cpp)
target_link_libraries(pcl_hfl_gtest_main PUBLIC GTest::gtest)
foreach(src ${PCL_HFL_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name IN_LIST PCL_HFL_TRAINING_TESTS AND NOT PCL_HFL_BUILD_TRAINING)
    continue()
  endif()
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(${name} PRIVATE
    PCL_HFL_SHARED_DIR="${PCL_HFL_SHARED_DIR}" PCL_HFL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PCL_HFL_BINARY_DIR="${PROJECT_BINARY_DIR}")
  # pcl_io: tests write and read clouds with PCL's own I/O to check ours (the libraries do not link it).
  target_link_libraries(${name} PRIVATE GTest::gtest pcl_hfl_gtest_main nlohmann_json::nlohmann_json ZLIB::ZLIB
                        PkgConfig::LIBDEFLATE PkgConfig::XXHASH pcl_io)
  if(name IN_LIST PCL_HFL_TRAINING_TESTS)
    target_link_libraries(${name} PRIVATE pcl_hfl::training ${TORCH_LIBRARIES})
  elseif(name IN_LIST PCL_HFL_INFERENCE_TESTS)
    target_link_libraries(${name} PRIVATE pcl_hfl::inference)
  elseif(name STREQUAL test_simulation)
    target_link_libraries(${name} PRIVATE pcl_hfl::simulation)
  elseif(name STREQUAL test_bags)
    target_link_libraries(${name} PRIVATE pcl_hfl::bags)
    target_compile_definitions(${name} PRIVATE PCL_HFL_ROS_PYTHON="${PCL_HFL_ROS_PYTHON}")
  else()
    target_link_libraries(${name} PRIVATE pcl_hfl::core)
  endif()
  add_test(NAME ${name} COMMAND ${name})
  # 77: every test of the suite skipped (test/gtest_main.cpp), shown by ctest as skipped.
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" TIMEOUT 900 SKIP_RETURN_CODE 77)
endforeach()
# The pipeline tests check that pcl_hfl_describe runs on jemalloc with its options where the tools link it.
if(PCL_HFL_JEMALLOC_LIBRARY)
  target_compile_definitions(test_pipeline_tools PRIVATE PCL_HFL_TOOLS_USE_JEMALLOC)
endif()
