# SPDX-License-Identifier: BSD-3-Clause
# libFuzzer targets, one per reader (docs/reliability.md), built with clang in a build of their own: the core sources
# they need are instrumented for coverage and compiled with the sanitizers, and accept every checksum
# (FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION) so that mutations reach the parsers behind them. scripts/fuzz.sh
# configures it, builds the targets (pcl_hfl_fuzzers), writes the seed corpora and runs each target.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PCL_HFL_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-14 "
                      "-DCMAKE_C_COMPILER=clang-14, in a build directory of its own")
endif()
set(PCL_HFL_FUZZ_SANITIZERS "address,undefined" CACHE STRING "sanitizers of the fuzz build")
set(PCL_HFL_FUZZ_FLAGS -fsanitize=${PCL_HFL_FUZZ_SANITIZERS} -fno-sanitize-recover=all -fno-omit-frame-pointer -g)

# The readers and what they call, instrumented: a static library of the core sources they need (io, retrieval, the
# manifest, the official pickles, the model config parser), not the whole core, so that a CI run builds in minutes.
# A fuzz target that needs another core source fails to link: add its file here.
file(GLOB PCL_HFL_FUZZ_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/io/*.cpp ${PROJECT_SOURCE_DIR}/src/retrieval/*.cpp)
list(APPEND PCL_HFL_FUZZ_SOURCES
  ${PROJECT_SOURCE_DIR}/src/point_types.cpp ${PROJECT_SOURCE_DIR}/src/threading.cpp ${PROJECT_SOURCE_DIR}/src/data_files.cpp
  ${PROJECT_SOURCE_DIR}/src/datasets/dataset_manifest.cpp ${PROJECT_SOURCE_DIR}/src/datasets/sequence.cpp
  ${PROJECT_SOURCE_DIR}/src/datasets/map_poses.cpp
  ${PROJECT_SOURCE_DIR}/src/datasets/official_pickles.cpp ${PROJECT_SOURCE_DIR}/src/model/model_config.cpp
  ${PROJECT_SOURCE_DIR}/src/model/state_dict.cpp ${PROJECT_SOURCE_DIR}/src/model/network_structure.cpp
  ${PROJECT_SOURCE_DIR}/src/model/network_weights.cpp ${PROJECT_SOURCE_DIR}/src/filters/preprocessing.cpp
  # the ROS message decoders and the ROS 2 bag reader (pcl_hfl::bags; ROS 1 bags are rosbag_storage's, not built here)
  ${PROJECT_SOURCE_DIR}/src/bags/ros_messages.cpp ${PROJECT_SOURCE_DIR}/src/bags/point_cloud2.cpp
  ${PROJECT_SOURCE_DIR}/src/bags/bag_reader.cpp ${PROJECT_SOURCE_DIR}/src/bags/ros1_bag_reader.cpp
  ${PROJECT_SOURCE_DIR}/src/bags/ros2_bag_reader.cpp)
# FAISS's BLAS/LAPACK forwarders go into each program, not the archive: libfaiss.a comes after the archive on the
# link line, so forwarders inside it would never be pulled in for FAISS's references.
set(PCL_HFL_FUZZ_LAPACK ${PROJECT_SOURCE_DIR}/src/retrieval/faiss_lapack.cpp)
list(REMOVE_ITEM PCL_HFL_FUZZ_SOURCES ${PCL_HFL_FUZZ_LAPACK})
add_library(pcl_hfl_fuzz_core STATIC ${PCL_HFL_FUZZ_SOURCES})
target_include_directories(pcl_hfl_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src)
target_include_directories(pcl_hfl_fuzz_core SYSTEM PUBLIC ${PCL_INCLUDE_DIRS} ${PCL_HFL_FAISS_INCLUDE_DIR})
target_compile_definitions(pcl_hfl_fuzz_core PUBLIC ${PCL_DEFINITIONS}
  PRIVATE FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION PCL_HFL_DATA_DIR_BUILD="${PROJECT_SOURCE_DIR}"
          PCL_HFL_DATA_DIR_INSTALL="${CMAKE_INSTALL_FULL_DATADIR}/pcl_hfl")
target_compile_options(pcl_hfl_fuzz_core PRIVATE -fsanitize=fuzzer-no-link ${PCL_HFL_FUZZ_FLAGS})
target_link_libraries(pcl_hfl_fuzz_core
  PUBLIC pcl_common pcl_kdtree pcl_search Eigen3::Eigen OpenMP::OpenMP_CXX ${PCL_HFL_LZ4_LIBRARY} ZLIB::ZLIB
         nlohmann_json::nlohmann_json PkgConfig::XXHASH PkgConfig::LIBDEFLATE SQLite::SQLite3 ${PCL_HFL_FAISS_LIBRARY}
         ${CMAKE_DL_LIBS})
target_link_options(pcl_hfl_fuzz_core INTERFACE -fsanitize=${PCL_HFL_FUZZ_SANITIZERS})

add_custom_target(pcl_hfl_fuzzers)
# fuzz_<target> SOURCE [DEFINITION] [EXTRA SOURCES...]: one executable per reader.
function(pcl_hfl_add_fuzzer target source)
  add_executable(fuzz_${target} ${source} ${ARGN} ${PCL_HFL_FUZZ_LAPACK})
  target_include_directories(fuzz_${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer-no-link ${PCL_HFL_FUZZ_FLAGS})
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,${PCL_HFL_FUZZ_SANITIZERS})
  target_link_libraries(fuzz_${target} PRIVATE pcl_hfl_fuzz_core)
  add_dependencies(pcl_hfl_fuzzers fuzz_${target})
endfunction()

pcl_hfl_add_fuzzer(pcd fuzz_pcd.cpp)
pcl_hfl_add_fuzzer(descriptor_file fuzz_descriptor_file.cpp)
pcl_hfl_add_fuzzer(index fuzz_index.cpp)
pcl_hfl_add_fuzzer(torch_archive fuzz_pickle.cpp)
target_compile_definitions(fuzz_torch_archive PRIVATE PCL_HFL_FUZZ_TORCH_ARCHIVE)
pcl_hfl_add_fuzzer(unpickle fuzz_pickle.cpp)
target_compile_definitions(fuzz_unpickle PRIVATE PCL_HFL_FUZZ_UNPICKLE)
pcl_hfl_add_fuzzer(positions fuzz_csv.cpp)
target_compile_definitions(fuzz_positions PRIVATE PCL_HFL_FUZZ_POSITIONS)
pcl_hfl_add_fuzzer(manifest fuzz_csv.cpp)
target_compile_definitions(fuzz_manifest PRIVATE PCL_HFL_FUZZ_MANIFEST)
pcl_hfl_add_fuzzer(pose_files fuzz_csv.cpp)
target_compile_definitions(fuzz_pose_files PRIVATE PCL_HFL_FUZZ_POSE_FILES)
pcl_hfl_add_fuzzer(official_pickles fuzz_official_pickles.cpp)
pcl_hfl_add_fuzzer(model_config fuzz_model_config.cpp)
pcl_hfl_add_fuzzer(weights fuzz_weights.cpp)
pcl_hfl_add_fuzzer(ros_messages fuzz_ros_messages.cpp)
pcl_hfl_add_fuzzer(ros2_bag fuzz_ros2_bag.cpp)

add_executable(fuzz_seeds fuzz_seeds.cpp ${PCL_HFL_FUZZ_LAPACK})
target_compile_options(fuzz_seeds PRIVATE ${PCL_HFL_FUZZ_FLAGS})
# The seeds are written with PCL's own writer (its three PCD layouts), so this program alone links pcl_io.
target_include_directories(fuzz_seeds PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fuzz_seeds PRIVATE pcl_hfl_fuzz_core pcl_io)
add_dependencies(pcl_hfl_fuzzers fuzz_seeds)
