cmake_minimum_required(VERSION 3.16)
# C is needed: PCL's VTK/MPI targets require the C language to be enabled.
project(pcl_hfl VERSION 0.1.0 LANGUAGES C CXX)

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

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(PCL 1.13 REQUIRED COMPONENTS common io kdtree search filters)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Torch REQUIRED)
find_package(Boost REQUIRED COMPONENTS program_options)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# Exact descriptor search multiplies float32 matrices through BLAS (OpenBLAS on Debian) GEMM.
find_package(BLAS REQUIRED)

# Every room of the library is one folder under src/; new files join the build without editing this file.
file(GLOB_RECURSE PCL_HFL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(pcl_hfl SHARED ${PCL_HFL_SOURCES})
add_library(pcl_hfl::pcl_hfl ALIAS pcl_hfl)
target_include_directories(pcl_hfl
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_include_directories(pcl_hfl SYSTEM PUBLIC ${PCL_INCLUDE_DIRS})
target_compile_definitions(pcl_hfl PUBLIC ${PCL_DEFINITIONS}
  PRIVATE PCL_HFL_DATA_DIR_BUILD="${CMAKE_CURRENT_SOURCE_DIR}"
          PCL_HFL_DATA_DIR_INSTALL="${CMAKE_INSTALL_FULL_DATADIR}/pcl_hfl")
# LibTorch stays private: public headers never include it, so consumers need no LibTorch CMake.
target_link_libraries(pcl_hfl
  PUBLIC pcl_common pcl_io pcl_kdtree pcl_search pcl_filters Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE ${TORCH_LIBRARIES} ZLIB::ZLIB nlohmann_json::nlohmann_json BLAS::BLAS)
target_compile_options(pcl_hfl PRIVATE -Wall -Wextra -Wno-unused-parameter)
set_target_properties(pcl_hfl PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})

if(PCL_HFL_BUILD_TOOLS)
  file(GLOB PCL_HFL_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/pcl_hfl_*.cpp)
  # Compiled once for all tools (not installed).
  add_library(pcl_hfl_tool_support STATIC tools/tool_common.cpp tools/progress.cpp)
  target_include_directories(pcl_hfl_tool_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tools)
  target_link_libraries(pcl_hfl_tool_support PUBLIC pcl_hfl::pcl_hfl Boost::program_options)
  foreach(src ${PCL_HFL_TOOL_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE pcl_hfl_tool_support)
    install(TARGETS ${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endforeach()
endif()

if(PCL_HFL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

if(PCL_HFL_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# ---- install + package ----
install(TARGETS pcl_hfl EXPORT pcl_hflTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/pcl_hfl DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pcl_hfl/models)
install(DIRECTORY share/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pcl_hfl/share PATTERN "cmake" EXCLUDE)
install(EXPORT pcl_hflTargets NAMESPACE pcl_hfl:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl)
configure_package_config_file(share/cmake/pcl_hflConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl
  PATH_VARS CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/pcl_hflConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pcl_hfl)
