# libFuzzer targets, one per reader (docs/reliability.md), built with clang in a build of their own: the core library
# of that build is instrumented for coverage and compiled with the sanitizers, and accepts every checksum
# (FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION) so that mutations reach the parsers behind them. scripts/fuzz.sh
# configures it, builds the targets (pcl_hfl_fuzzers), writes the seed corpora and runs each target.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PCL_HFL_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-14 "
                      "-DCMAKE_C_COMPILER=clang-14, in a build directory of its own")
endif()
set(PCL_HFL_FUZZ_SANITIZERS "address,undefined" CACHE STRING "sanitizers of the fuzz build")
set(PCL_HFL_FUZZ_FLAGS -fsanitize=${PCL_HFL_FUZZ_SANITIZERS} -fno-sanitize-recover=all -fno-omit-frame-pointer -g)

target_compile_options(pcl_hfl_core PRIVATE -fsanitize=fuzzer-no-link ${PCL_HFL_FUZZ_FLAGS})
target_compile_definitions(pcl_hfl_core PRIVATE FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION)
target_link_options(pcl_hfl_core PUBLIC -fsanitize=${PCL_HFL_FUZZ_SANITIZERS})

add_custom_target(pcl_hfl_fuzzers)
# fuzz_<target> SOURCE [DEFINITION] [EXTRA SOURCES...]: one executable per reader.
function(pcl_hfl_add_fuzzer target source)
  add_executable(fuzz_${target} ${source} ${ARGN})
  target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer-no-link ${PCL_HFL_FUZZ_FLAGS})
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,${PCL_HFL_FUZZ_SANITIZERS})
  target_link_libraries(fuzz_${target} PRIVATE pcl_hfl::core)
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
# The config parser lives in the model library but needs no LibTorch: its one source is compiled in.
pcl_hfl_add_fuzzer(model_config fuzz_model_config.cpp ${PROJECT_SOURCE_DIR}/src/model/model_config.cpp)

add_executable(fuzz_seeds fuzz_seeds.cpp)
target_include_directories(fuzz_seeds PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_options(fuzz_seeds PRIVATE ${PCL_HFL_FUZZ_FLAGS})
target_link_libraries(fuzz_seeds PRIVATE pcl_hfl::core)
add_dependencies(pcl_hfl_fuzzers fuzz_seeds)
