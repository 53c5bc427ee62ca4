#!/usr/bin/env bash
# Install the built tree into a temporary prefix and build share/consumer against it with find_package(pcl_hfl).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build}
PREFIX=$(mktemp -d)
trap 'rm -rf "$PREFIX"' EXIT
cmake --install "$BUILD_DIR" --prefix "$PREFIX/usr" >/dev/null
cmake -S share/consumer -B "$PREFIX/consumer-build" -DCMAKE_PREFIX_PATH="$PREFIX/usr" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$PREFIX/consumer-build" -j"$(nproc)" >/dev/null
LD_LIBRARY_PATH="$PREFIX/usr/lib:${LD_LIBRARY_PATH:-}" "$PREFIX/consumer-build/pcl_hfl_consumer"
echo "install tree consumer: 1 passed, 0 failed"
