#!/usr/bin/env bash
# The whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer (leak checking included): configures
# $PCL_HFL_ASAN_BUILD_DIR (default /tmp/asan-build) with -DPCL_HFL_SANITIZE=address,undefined, builds it and runs
# ctest there; extra arguments go to ctest (e.g. -R test_retrieval). Any report fails the test that caused it.
# A full build with LibTorch takes long on 2 cores: JOBS=1 nice -n 10 scripts/sanitize.sh (docs/reliability.md).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${PCL_HFL_ASAN_BUILD_DIR:-/tmp/asan-build}
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPCL_HFL_SANITIZE=address,undefined \
  -DPCL_HFL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$BUILD" -j"${JOBS:-$(nproc)}"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/scripts/lsan.supp:print_suppressions=0}
(cd "$BUILD" && ctest --output-on-failure -j1 "$@")
