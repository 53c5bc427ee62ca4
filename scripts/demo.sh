#!/usr/bin/env bash
# The main job, end to end: install what is missing, build, then describe sample submaps, index them and query the
# index. Uses the official weights in $WEIGHTS (e.g. hotformerloc_cs-wild-places.pth) when given; otherwise seeded
# random weights (the pipeline runs, but the descriptors carry no place information: no trained model ships yet).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
BIN=${PCL_HFL_BUILD_DIR:-build}
PRESET=${PRESET:-cs-wild-places}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

samples=()
if [ -d ../shared/data/hku_livox_loop1/scans ]; then
  # real keyframes of a courtyard loop: the last ones revisit the first ones
  for i in 000000 000010 000020 000300 000310; do samples+=("../shared/data/hku_livox_loop1/scans/$i.pcd"); done
else
  # no shared data: synthetic submaps (a ground plane with trees), written as ascii PCD
  for s in 1 2 3; do
    f="$WORK/synthetic_$s.pcd"
    awk -v seed="$s" 'BEGIN { srand(seed); n = 6000;
      printf "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH %d\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA ascii\n", n, n;
      for (t = 0; t < 12; t++) { tx[t] = rand() * 40 - 20; ty[t] = rand() * 40 - 20 }
      for (i = 0; i < n; i++) {
        if (i % 3 == 0) { printf "%.3f %.3f %.3f\n", rand() * 60 - 30, rand() * 60 - 30, rand() * 0.2 }
        else { t = int(rand() * 12); a = rand() * 6.2832; printf "%.3f %.3f %.3f\n", tx[t] + 0.4 * cos(a), ty[t] + 0.4 * sin(a), rand() * 8 }
      } }' > "$f"
    samples+=("$f")
  done
fi

if [ -n "${WEIGHTS:-}" ]; then MODEL=(--preset "$PRESET" --weights "$WEIGHTS"); else
  echo "demo: no \$WEIGHTS given: using random weights (the pipeline runs; the matches mean nothing)" >&2
  MODEL=(--preset "$PRESET" --random-weights)
fi
echo "== octree of ${samples[0]} (preprocessing + octree + windows, median of 20)" >&2
"$BIN/bench/bench_octree" "${samples[0]}" --runs 20
echo "== describe ${#samples[@]} submaps with the $PRESET model" >&2
"$BIN/pcl_hfl_describe" "${MODEL[@]}" --combine --time "${samples[@]}" "$WORK/map.desc"
"$BIN/pcl_hfl_index" -o "$WORK/map.hfli" "$WORK/map.desc"
echo "== top-3 matches of every submap against the map (TSV: query rank name distance x y z)" >&2
"$BIN/pcl_hfl_query" -i "$WORK/map.hfli" -k 3 "$WORK/map.desc"
