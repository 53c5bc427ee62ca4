#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Configure and build pcl_hfl into ./build (or $PCL_HFL_BUILD_DIR). Incremental on re-runs.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${PCL_HFL_BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc)}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build "$BUILD_DIR" -j"$JOBS"
