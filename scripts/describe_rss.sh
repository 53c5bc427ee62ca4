#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Resident memory of one pcl_hfl_describe process over many clouds (docs/reliability.md): N inputs (links to 16
# synthetic clouds of P points, so that every input is a distinct path), the compact model (the structure of the
# tests' tiny model, share/training/compact.cfg) with seeded random weights, one output per cloud into a directory
# (or one combined database with --combine). Samples VmRSS every 2 s with the number of outputs written so far.
#   scripts/describe_rss.sh [N (10000)] [P (2000)] [--combine]
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-10000}
P=${2:-2000}
COMBINE=${3:-}
BIN=${PCL_HFL_BUILD_DIR:-build}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/pcl_hfl_rss_XXXXXX")
trap 'rm -rf "$WORK"' EXIT
python3 - "$WORK" "$P" <<'PY'
import random, sys
work, points = sys.argv[1], int(sys.argv[2])
for c in range(16):
    rnd = random.Random(c)
    with open(f"{work}/src{c}.pcd", "w") as f:
        f.write(f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {points}\nHEIGHT 1\n"
                f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA ascii\n")
        for _ in range(points):
            f.write(f"{rnd.uniform(-20, 20):.3f} {rnd.uniform(-20, 20):.3f} {rnd.uniform(0, 8):.3f}\n")
PY
mkdir -p "$WORK/in" "$WORK/out"
for i in $(seq 0 $((N - 1))); do ln -s "$WORK/src$((i % 16)).pcd" "$WORK/in/$(printf %06d "$i").pcd"; done
ls "$WORK"/in/*.pcd > "$WORK/list.txt"
OUT="$WORK/out"
[ "$COMBINE" = --combine ] && OUT="$WORK/all.desc"
"$BIN/pcl_hfl_describe" -q --threads 1 --normalize --model-config share/training/compact.cfg --random-weights --seed 3 \
  $COMBINE --list "$WORK/list.txt" "$OUT" 2>"$WORK/describe.log" &
pid=$!
echo "seconds described rss_mib"
start=$(date +%s)
while kill -0 "$pid" 2>/dev/null; do
  rss=$(awk '/VmRSS/ {print int($2 / 1024)}' "/proc/$pid/status" 2>/dev/null || true)
  [ -n "$rss" ] && echo "$(( $(date +%s) - start )) $(ls "$WORK/out" | wc -l) $rss"
  sleep 2
done
wait "$pid"
tail -1 "$WORK/describe.log"
