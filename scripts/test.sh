#!/usr/bin/env bash
# Install dependencies, build, run the whole test suite, then build and run a consumer program against the
# installed package (proves find_package(pcl_hfl) works).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
BUILD_DIR=${PCL_HFL_BUILD_DIR:-build}
(cd "$BUILD_DIR" && ctest --output-on-failure -j1)
scripts/test_install.sh "$BUILD_DIR"
