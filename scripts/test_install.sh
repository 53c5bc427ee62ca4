#!/usr/bin/env bash
# Install the built tree into a temporary prefix, build share/consumer against it with find_package(pcl_hfl), and
# run the consumers and the installed tools as a user would (no LD_LIBRARY_PATH: the RPATH must find the libraries).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build}
PREFIX=$(mktemp -d)
trap 'rm -rf "$PREFIX"' EXIT
cmake --install "$BUILD_DIR" --prefix "$PREFIX/usr" >/dev/null
cmake -S share/consumer -B "$PREFIX/consumer-build" -DCMAKE_PREFIX_PATH="$PREFIX/usr" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$PREFIX/consumer-build" -j"$(nproc)" >/dev/null
failed=0
check() {  # name, command...
  if "${@:2}"; then echo "install tree: $1 passed"; else echo "install tree: $1 FAILED"; failed=$((failed + 1)); fi
}
bin="$PREFIX/consumer-build"
check "core consumer" "$bin/pcl_hfl_core_consumer"
check "core consumer (PCL_NO_PRECOMPILE)" "$bin/pcl_hfl_core_consumer_no_precompile"
check "core consumer does not load LibTorch" bash -c "! ldd '$bin/pcl_hfl_core_consumer' | grep -q libtorch"
check "model consumer" "$bin/pcl_hfl_model_consumer"
check "installed tools start (RPATH)" bash -c "'$PREFIX/usr/bin/pcl_hfl_describe' -h >/dev/null && '$PREFIX/usr/bin/pcl_hfl_index' -h >/dev/null"
check "pcl_hfl_index does not load LibTorch" bash -c "! ldd '$PREFIX/usr/bin/pcl_hfl_index' | grep -q libtorch"
check "batch_index.sh installed executable" test -x "$PREFIX/usr/share/pcl_hfl/scripts/batch_index.sh"
echo "install tree: $((7 - failed)) passed, $failed failed"
[ "$failed" -eq 0 ]
