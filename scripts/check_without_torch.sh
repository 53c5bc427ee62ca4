#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Builds and tests everything but training as on a machine without LibTorch: in a private mount namespace (root, as
# `unshare -m` needs) every file of libtorch-dev and of the LibTorch run-time libraries is hidden, then
# `cmake -DPCL_HFL_BUILD_TRAINING=OFF`, a build and the test suite run in BUILD_DIR (default build-without-torch).
# A source that still included a LibTorch header, a target that still linked it, or a test that still loaded it
# fails here.
#   scripts/check_without_torch.sh [BUILD_DIR] [ctest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build-without-torch}
shift || true
if [ "$(id -u)" -ne 0 ]; then
  echo "check_without_torch: needs root (a private mount namespace)" >&2
  exit 2
fi
exec unshare -m bash -s "$BUILD_DIR" "$@" <<'EOF_INNER'
set -euo pipefail
BUILD_DIR=$1
shift
empty=$(mktemp -d)
hidden=0
for dir in /usr/include/torch /usr/include/ATen /usr/include/c10 /usr/include/caffe2 \
           /usr/lib/x86_64-linux-gnu/cmake/Torch /usr/lib/x86_64-linux-gnu/cmake/ATen /usr/lib/x86_64-linux-gnu/cmake/Caffe2; do
  [ -d "$dir" ] && mount --bind "$empty" "$dir" && hidden=$((hidden + 1))
done
for lib in /usr/lib/x86_64-linux-gnu/libtorch*.so* /usr/lib/x86_64-linux-gnu/libc10.so* \
           /usr/lib/x86_64-linux-gnu/libcaffe2*.so* /usr/lib/x86_64-linux-gnu/libshm.so*; do
  [ -e "$lib" ] && mount --bind /dev/null "$lib" && hidden=$((hidden + 1))
done
echo "check_without_torch: $hidden LibTorch paths hidden" >&2
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DPCL_HFL_BUILD_TRAINING=OFF >/dev/null
cmake --build "$BUILD_DIR" -j"$(nproc)"
cd "$BUILD_DIR"
ctest --output-on-failure "$@"
EOF_INNER
