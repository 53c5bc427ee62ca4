#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Builds the libFuzzer targets of every reader (fuzz/, clang-14, AddressSanitizer + UndefinedBehaviorSanitizer) in
# $PCL_HFL_FUZZ_BUILD_DIR (default build-fuzz in the checkout), writes their seed corpora (fuzz_seeds, plus the small files of
# ../shared when it is there) and runs each target on its corpus. Any crash, leak, sanitizer report, foreign
# exception or over-long message stops the script with the target's exit status; the reproducer is left in the
# build directory (crash-*, leak-*, timeout-*).
#   scripts/fuzz.sh [SECONDS] [TARGET...]      each target for SECONDS (default 60), all targets by default
#   FUZZ_RUNS=1000000 scripts/fuzz.sh 1800 pcd  stop after 1M executions or 30 minutes, whichever comes first
# docs/reliability.md records the figures of the long runs and the command that made them.
set -euo pipefail
cd "$(dirname "$0")/.."
# Absolute: the targets run from inside it. The default lies in this checkout, so checkouts never share one.
BUILD=$(realpath -m "${PCL_HFL_FUZZ_BUILD_DIR:-build-fuzz}")
CORPUS=${PCL_HFL_FUZZ_CORPUS:-$BUILD/corpus}
SECONDS_EACH=${1:-60}
shift || true
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(pcd descriptor_file index torch_archive unpickle official_pickles positions manifest pose_files model_config weights ros_messages ros2_bag)

cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
  -DPCL_HFL_BUILD_FUZZERS=ON -DPCL_HFL_BUILD_TESTS=OFF -DPCL_HFL_BUILD_TOOLS=OFF -DPCL_HFL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$BUILD" --target pcl_hfl_fuzzers -j"${JOBS:-$(nproc)}"

"$BUILD/fuzz/fuzz_seeds" "$CORPUS/seeds"
SHARED=../shared
small() { find "$@" -type f -size -64k 2>/dev/null || true; }
if [ -d "$SHARED" ]; then
  for f in $(small "$SHARED/data/pcd_samples" "$SHARED/fixtures/hotformerloc" -name '*.pcd'); do
    install -m 0644 "$f" "$CORPUS/seeds/pcd/shared_$(echo "$f" | tr '/' '_')"
  done
  for f in $(small "$SHARED/fixtures/official_pickles" -name '*.pickle'); do
    install -m 0644 "$f" "$CORPUS/seeds/unpickle/"
    install -m 0644 "$f" "$CORPUS/seeds/official_pickles/"
  done
  for f in $(small "$SHARED/fixtures/hotformerloc" -name 'model.cfg'); do
    install -m 0644 "$f" "$CORPUS/seeds/model_config/shared_$(echo "$f" | tr '/' '_')"
  done
fi
for f in models/*.cfg share/training/*.cfg; do install -m 0644 "$f" "$CORPUS/seeds/model_config/"; done

for t in "${TARGETS[@]}"; do
  mkdir -p "$CORPUS/$t"
  log="$BUILD/fuzz_$t.log"
  echo "== fuzz_$t: ${SECONDS_EACH} s${FUZZ_RUNS:+ or $FUZZ_RUNS runs}, log $log"
  status=0
  max_len=65536
  [ "$t" = pcd ] && max_len=8192  # PCL's reader is slow on large inputs; headers and short data find the bugs
  [ "$t" = weights ] && max_len=262144  # a whole weights file: the smallest network's is ~160 KB
  (cd "$BUILD" && "$BUILD/fuzz/fuzz_$t" -max_total_time="$SECONDS_EACH" ${FUZZ_RUNS:+-runs=$FUZZ_RUNS} \
     -max_len=$max_len -timeout=20 -rss_limit_mb=2048 -print_final_stats=1 "$CORPUS/$t" "$CORPUS/seeds/$t" \
     >"$log" 2>&1) || status=$?
  grep -E '^(#[0-9]+.*(INITED|DONE)|Done [0-9]+ runs|stat::(number_of_executed_units|peak_rss_mb))|SUMMARY|ERROR|message of|foreign' \
    "$log" || true
  [ "$status" = 0 ] || { echo "fuzz_$t failed (exit $status): see $log"; exit "$status"; }
done
