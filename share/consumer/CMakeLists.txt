# A tiny downstream project: proves an installed pcl_hfl is usable with find_package.
cmake_minimum_required(VERSION 3.16)
project(pcl_hfl_consumer C CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(pcl_hfl REQUIRED)
add_executable(pcl_hfl_consumer main.cpp)
target_link_libraries(pcl_hfl_consumer PRIVATE pcl_hfl::pcl_hfl)
target_compile_definitions(pcl_hfl_consumer PRIVATE PCL_HFL_INSTALLED_DATA_DIR="${pcl_hfl_DATA_DIR}")
