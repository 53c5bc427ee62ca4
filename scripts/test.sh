#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Install dependencies, build, run the whole test suite, then build and run a consumer program against the
# installed package (proves find_package(pcl_hfl) works), then a short bounded fuzz pass of every reader: the fuzz
# targets (clang, ASan+UBSan, a build of their own in $PCL_HFL_FUZZ_BUILD_DIR, default BUILD_DIR-fuzz) for
# $PCL_HFL_FUZZ_SECONDS each (default 15, 0 skips the pass) on seeds from the repository and ../shared when present.
# A crash, leak, sanitizer report or over-long message fails the run (docs/reliability.md).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
BUILD_DIR=${PCL_HFL_BUILD_DIR:-build}
(cd "$BUILD_DIR" && ctest --output-on-failure -j1)
scripts/test_install.sh "$BUILD_DIR"
FUZZ_SECONDS=${PCL_HFL_FUZZ_SECONDS:-15}
if [ "$FUZZ_SECONDS" != 0 ]; then
  PCL_HFL_FUZZ_BUILD_DIR=${PCL_HFL_FUZZ_BUILD_DIR:-$BUILD_DIR-fuzz} scripts/fuzz.sh "$FUZZ_SECONDS"
fi
