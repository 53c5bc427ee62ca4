# SPDX-License-Identifier: BSD-3-Clause
# A tiny downstream project: proves an installed pcl_hfl is usable with find_package, through the core and inference libraries and
# both PCL routes (precompiled instantiations, and PCL_NO_PRECOMPILE with PCL's template bodies in the program).
cmake_minimum_required(VERSION 3.16)
project(pcl_hfl_consumer C CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(pcl_hfl REQUIRED)

# Core only: no LibTorch in this program.
add_executable(pcl_hfl_core_consumer core_consumer.cpp)
target_link_libraries(pcl_hfl_core_consumer PRIVATE pcl_hfl::core)
target_compile_definitions(pcl_hfl_core_consumer PRIVATE PCL_HFL_INSTALLED_DATA_DIR="${pcl_hfl_DATA_DIR}")

add_executable(pcl_hfl_core_consumer_no_precompile core_consumer.cpp)
target_link_libraries(pcl_hfl_core_consumer_no_precompile PRIVATE pcl_hfl::core)
target_compile_definitions(pcl_hfl_core_consumer_no_precompile PRIVATE PCL_NO_PRECOMPILE
                           PCL_HFL_INSTALLED_DATA_DIR="${pcl_hfl_DATA_DIR}")

# The inference library: the PCL estimator and the place-recognition facade (no LibTorch either).
add_executable(pcl_hfl_model_consumer model_consumer.cpp)
target_link_libraries(pcl_hfl_model_consumer PRIVATE pcl_hfl::inference)
