#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The whole job on data you did not have to find: install what is missing, build, simulate a small forest (two
# ground runs on two days, the second walked the other way), cut one lidar scan per metre of each run (what a robot
# hands the tools: 30 m around the sensor, ground kept), describe them with the default model, index the first run,
# query it with the held-out second run, and score it: the AR@1 / AR@1 % / MRR table, the recall curve and a
# bird's-eye picture of each query's top match.
# Outputs in $DEMO_OUT (default $TMPDIR/pcl_hfl_demo, /tmp/pcl_hfl_demo without TMPDIR). Set PCL_HFL_DEMO_SKIP_BUILD=1 to use the tools in $PCL_HFL_BIN.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
if [ "${PCL_HFL_DEMO_SKIP_BUILD:-0}" != 1 ]; then
  scripts/install_deps.sh
  scripts/build.sh
fi
BIN=${PCL_HFL_BIN:-$ROOT/${PCL_HFL_BUILD_DIR:-build}}
OUT=${DEMO_OUT:-${TMPDIR:-/tmp}/pcl_hfl_demo}
THREADS=${THREADS:-$(nproc)}
# Seed 7: not one of the worlds the default model was trained on (forests 1-3, towns 1-2).
SEED=${SEED:-7}
mkdir -p "$OUT"
T0=$SECONDS
say() { printf '== [%3d s] %s\n' $((SECONDS - T0)) "$*" >&2; }

# The model: the shipped default when its weights exist, else the same architecture with seeded random weights.
if [ -f "$ROOT/models/default.pth" ] && [ -f "$ROOT/models/default.cfg" ]; then
  MODEL=()   # no model flags: the tools' default
  say "model: the default model (models/default.cfg)"
else
  MODEL=(--model-config "$ROOT/share/training/default.cfg" --random-weights --seed 1)
  cat >&2 <<'EOF'
######################################################################################################
##  NO TRAINED DEFAULT MODEL YET (models/default.pth is missing): this demo uses the default model's  ##
##  architecture with RANDOM WEIGHTS (--random-weights --seed 1). The pipeline runs end to end, but   ##
##  the scores below are those of an untrained network, NOT of the default model.                     ##
######################################################################################################
EOF
fi

W="$OUT/world"
if [ ! -f "$W/world.json" ]; then
  say "simulate a 250 m forest (seed $SEED): two 150 m ground runs on two days"
  "$BIN/pcl_hfl_simulate" -o "$W" --scale tiny --kind forest --seed "$SEED" --route-length 150 --threads "$THREADS" \
    -q --no-realism --overwrite
fi
runs=(); for r in "$W"/runs/*/; do runs+=("$(basename "$r")"); done
[ ${#runs[@]} -ge 2 ] || { echo "demo: the world has fewer than two ground runs" >&2; exit 1; }
say "one scan per metre of ${runs[0]} and ${runs[1]} (30 m around the sensor, ground kept, 0.4 m voxels)"
for r in "${runs[0]}" "${runs[1]}"; do
  "$BIN/pcl_hfl_dataset" submaps ground "$W/runs/$r" --every-metres 1 --window-frames 0 --keep-ground --voxel 0.4 \
    --radius 30 --min-points 1000 --run "$r" --threads "$THREADS" --resume -q --output "$OUT/scans/$r"
done

# Cloud lists and positions (name = absolute cloud path, as pcl_hfl_describe names descriptors).
awk -F, 'BEGIN { print "name,x,y,z,run" }
  FNR == 1 { dir = FILENAME; sub(/[^\/]*$/, "", dir); delete col; for (i = 1; i <= NF; i++) col[$i] = i; next }
  { f = $col["file"]; if (f !~ /^\//) f = dir f; print f "," $col["x"] "," $col["y"] "," $col["z"] "," $col["run"] }' \
  "$OUT/scans/${runs[0]}/submaps.csv" "$OUT/scans/${runs[1]}/submaps.csv" >"$OUT/meta.csv"
awk -F, -v q="${runs[1]}" 'NR > 1 && $5 != q { print $1 }' "$OUT/meta.csv" >"$OUT/map.list"
awk -F, -v q="${runs[1]}" 'NR > 1 && $5 == q { print $1 }' "$OUT/meta.csv" >"$OUT/queries.list"
# describe PREFIX MODEL-OPTIONS...: the map and query lists into $OUT/PREFIXmap.desc and $OUT/PREFIXqueries.desc.
describe() {
  local prefix=$1 l
  shift
  for l in map queries; do
    "$BIN/pcl_hfl_describe" "$@" --threads "$THREADS" -q --combine --list "$OUT/$l.list" "$OUT/$prefix$l.desc"
  done
}
say "describe $(wc -l <"$OUT/map.list") map scans and $(wc -l <"$OUT/queries.list") query scans"
describe "" "${MODEL[@]}"
say "index the map"
"$BIN/pcl_hfl_index" -o "$OUT/map.hfli" --positions "$OUT/meta.csv" "$OUT/map.desc"
say "query: the top match of the first five queries (query rank name distance x y z)"
# (into a file first: piped into head, the query could die of SIGPIPE and, with pipefail, stop the demo)
"$BIN/pcl_hfl_query" -i "$OUT/map.hfli" -k 1 "$OUT/queries.desc" >"$OUT/top_matches.tsv"
head -6 "$OUT/top_matches.tsv"
say "score ${runs[1]} against ${runs[0]} (true positive within 10 m)"
"$BIN/pcl_hfl_eval" --database "$OUT/map.desc" --queries "$OUT/queries.desc" --metadata "$OUT/meta.csv" \
  --threshold 10 --csv "$OUT/recall.csv" --plot "$OUT/recall.png" --map-plot "$OUT/map.png"
if [ ${#MODEL[@]} -eq 0 ]; then
  say "for comparison: the same network with random weights (what the training added)"
  describe random_ --model-config "$ROOT/share/training/default.cfg" --random-weights --seed 1
  "$BIN/pcl_hfl_eval" --database "$OUT/random_map.desc" --queries "$OUT/random_queries.desc" \
    --metadata "$OUT/meta.csv" --threshold 10 --csv "$OUT/recall_random_weights.csv"
fi
say "done: $OUT/recall.png (recall@N), $OUT/map.png (bird's-eye: each query's top match, green right, red wrong)"
