#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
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
failed=0 passed=0
check() {  # name, command...
  if "${@:2}"; then echo "install tree: $1 passed"; passed=$((passed + 1))
  else echo "install tree: $1 FAILED"; failed=$((failed + 1)); fi
}
bin="$PREFIX/consumer-build"
check "core consumer" "$bin/pcl_hfl_core_consumer"
check "core consumer (PCL_NO_PRECOMPILE)" "$bin/pcl_hfl_core_consumer_no_precompile"
check "core consumer does not load LibTorch" bash -c "! ldd '$bin/pcl_hfl_core_consumer' | grep -q libtorch"
check "model consumer" "$bin/pcl_hfl_model_consumer"
check "model consumer does not load LibTorch" bash -c "! ldd '$bin/pcl_hfl_model_consumer' | grep -q libtorch"
check "installed tools start (RPATH)" bash -c "'$PREFIX/usr/bin/pcl_hfl_describe' -h >/dev/null && '$PREFIX/usr/bin/pcl_hfl_index' -h >/dev/null"
for tool in pcl_hfl_index pcl_hfl_describe pcl_hfl_query pcl_hfl_bench; do
  check "$tool does not load LibTorch" bash -c "! ldd '$PREFIX/usr/bin/$tool' | grep -q libtorch"
done
check "batch_index.sh installed executable" test -x "$PREFIX/usr/share/pcl_hfl/scripts/batch_index.sh"
if [ -f models/default.cfg ]; then
  # The shipped default model, found relative to the installed prefix, run from elsewhere with no model flags.
  awk 'BEGIN { srand(1); n = 6000; printf "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH %d\n", n
               printf "HEIGHT 1\nPOINTS %d\nDATA ascii\n", n
               for (i = 0; i < n; ++i) printf "%.3f %.3f %.3f\n", 50 * rand() - 25, 50 * rand() - 25, 10 * rand() }' \
    >"$PREFIX/cloud.pcd"
  check "installed default model describes a cloud with no model flags" bash -c \
    "cd / && '$PREFIX/usr/bin/pcl_hfl_describe' -q '$PREFIX/cloud.pcd' '$PREFIX/cloud.desc' && test -s '$PREFIX/cloud.desc'"
fi
# The Python package as CMake installs it (PCL_HFL_BUILD_PYTHON): found under the prefix, its RPATH finds the
# installed libraries, it loads no LibTorch, and the installed default model describes a cloud.
module=$(find "$PREFIX/usr" -name '_pcl_hfl*.so' -print -quit)
if [ -n "$module" ] && [ -f "$PREFIX/cloud.pcd" ]; then
  pydir=$(dirname "$(dirname "$module")")
  check "Python package imports from the prefix and describes with the default model" env -u PCL_HFL_MODELS_DIR \
    PYTHONPATH="$pydir" /usr/bin/python3 -c "
import os, sys, numpy as np, pcl_hfl
assert os.path.dirname(pcl_hfl.__file__).startswith('$PREFIX'), pcl_hfl.__file__
d = pcl_hfl.Model().describe(pcl_hfl.read_pcd('$PREFIX/cloud.pcd'))
assert d.shape == (256,) and np.isfinite(d).all()
assert 'libtorch' not in open('/proc/self/maps').read()"
fi
echo "install tree: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
