#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# make_sim_benchmark.sh: one command from nothing to a CS-Wild-Places-like benchmark of simulated forests and towns.
# Simulates each world with pcl_hfl_simulate, then cuts, splits and indexes it with pcl_hfl_dataset.
set -u -o pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: make_sim_benchmark.sh [options] OUT

Simulates the worlds (default: forest seeds 1-3, urban seeds 1-2) into OUT/worlds/<kind>_<seed>/, then turns them into
a CS-Wild-Places-like benchmark in OUT/benchmark/ with pcl_hfl_dataset (spec section 7):
  submaps/<world>/<run>/   ground submaps of every ground run (forests: a 2 s window every 2 s; towns, driven at
                           8 m/s: a 1 s window every 5 m), 30 m radius, CSF ground
                           removal (1 m cloth, rigidness 2, 0.5 m, slope smoothing), fewer than 4096 points dropped,
                           0.8 m Open3D voxels, PointNetVLAD normalization, fewer than 4096 points dropped again
  submaps/<world>/aerial/  aerial submaps on a 10 m grid over the world's aerial tiles, the same pipeline
                           (towns: a floor of --urban-min-points instead of 4096)
  regions/<world>_{test,val}.txt   the world's test regions (truth/test_regions.csv) and one validation disc
                           (--val-radius, on a stretch of the first ground run away from the test regions)
  splits/<world>/          ground-to-aerial split: train.csv (train + val), database.csv (all aerial submaps),
                           queries.csv (ground submaps inside the test regions)
  splits/<world>_g2g/      ground-to-ground split: database and queries = ground submaps inside the test regions
                           (every ground run against every other)
  pickles/                 official-layout pickles, paths relative to OUT/benchmark:
                           <world>_{training,validation}_queries.pickle (15 m positives, 60 m non-negatives),
                           <world>_evaluation_{database,query}.pickle (30 m) and <world>_g2g_evaluation_*.pickle
  train.csv                every world's train/val entries in one manifest for pcl_hfl_train --manifest; world k
                           (0-based, in --worlds order) is shifted by k * 10 km in x so that worlds never neighbour;
                           its aerial training clouds thinned to a --train-aerial-spacing grid
  meta/<world>.csv         name,x,y,z,run,time of the test clouds (aerial database, ground queries) for
                           pcl_hfl_eval --metadata / --map-plot: names are absolute cloud paths
Run names are <world>_<run> (e.g. forest_1_run_a_vlp16_spinning, forest_1_aerial).

Re-running the same command continues: finished worlds and steps are kept (OUT/benchmark/.done/), submaps resume.
Per-step wall times go to OUT/logs/times.tsv, each step's output to OUT/logs/<step>.log.

Options:
  --scale S           tiny | standard (default standard)
  --worlds LIST       comma-separated kind:seed (default forest:1,forest:2,forest:3,urban:1,urban:2)
  --simulate-args A   extra pcl_hfl_simulate options for every world, one string (e.g. "--size 500 --runs 3")
  --threads N         threads per tool (default 0: all cores)
  --val-radius M      radius of each world's validation disc in m (default 60; 0: no validation split)
  --urban-min-points N  the point floor of the towns' submaps (default 1500): a 30 m street submap keeps only
                      2,000-4,000 non-ground 0.8 m voxels (facades, cars, trees), so the forests' 4096 would drop
                      every ground submap of a town
  --forest-ground-rate HZ  ground submaps per second of the forests' walks (default 0.5: CS-Wild-Places' one
                      2 s window every 2 s; 1: overlapping windows every 1.3 m, twice the training clouds)
  --train-aerial-spacing M  aerial training clouds of train.csv on this grid only (a multiple of 10; default 10:
                      all; the per-world pickles and the validation clouds always keep all)
  --simulate-only     stop after the worlds (the dataset tool is not needed then)
  --dry-run           print the commands instead of running them (regions are then placeholders)
  --bin DIR           where the pcl_hfl_* tools are (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Exit status: 0 done; 1 a step failed (the step and its log are named; finished steps are kept and reused on a
re-run); 2 bad usage or a missing tool.
Example:
  share/scripts/make_sim_benchmark.sh --scale tiny --worlds forest:1,urban:1 simbench
  pcl_hfl_train --model-config share/training/compact.cfg --manifest simbench/benchmark/train.csv \
      --output-dir run --eval-dist 30 --val-skip-same-run
  pcl_hfl_eval --database all.desc --official-database simbench/benchmark/pickles/forest_1_evaluation_database.pickle \
      --official-queries simbench/benchmark/pickles/forest_1_evaluation_query.pickle \
      --dataset-root simbench/benchmark
EOF_USAGE
}

SCALE=standard
WORLDS=forest:1,forest:2,forest:3,urban:1,urban:2
SIM_ARGS=
THREADS=0
VAL_RADIUS=60
URBAN_MIN_POINTS=1500
TRAIN_AERIAL_SPACING=10
FOREST_GROUND_RATE=0.5
SIMULATE_ONLY=0
DRY=0
BIN=${PCL_HFL_BIN:-}
OUT=
while [ $# -gt 0 ]; do
  case "$1" in
    --scale) SCALE=${2:?--scale needs a value}; shift 2 ;;
    --worlds) WORLDS=${2:?--worlds needs a value}; shift 2 ;;
    --simulate-args) SIM_ARGS=${2?--simulate-args needs a value}; shift 2 ;;
    --threads) THREADS=${2:?--threads needs a value}; shift 2 ;;
    --val-radius) VAL_RADIUS=${2:?--val-radius needs a value}; shift 2 ;;
    --urban-min-points) URBAN_MIN_POINTS=${2:?--urban-min-points needs a value}; shift 2 ;;
    --train-aerial-spacing) TRAIN_AERIAL_SPACING=${2:?--train-aerial-spacing needs a value}; shift 2 ;;
    --forest-ground-rate) FOREST_GROUND_RATE=${2:?--forest-ground-rate needs a value}; shift 2 ;;
    --simulate-only) SIMULATE_ONLY=1; shift ;;
    --dry-run) DRY=1; shift ;;
    --bin) BIN=${2:?--bin needs a value}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "make_sim_benchmark.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) if [ -n "$OUT" ]; then echo "make_sim_benchmark.sh: one OUT only (see --help)" >&2; exit 2; fi; OUT=$1; shift ;;
  esac
done
[ -n "$OUT" ] || { usage >&2; exit 2; }
case "$SCALE" in tiny|standard) ;; *) echo "make_sim_benchmark.sh: --scale is tiny or standard" >&2; exit 2 ;; esac
case "$TRAIN_AERIAL_SPACING" in ''|*[!0-9]*|*[1-9]) echo "make_sim_benchmark.sh: --train-aerial-spacing is a multiple of 10" >&2; exit 2 ;; esac
case "$VAL_RADIUS" in ''|*[!0-9.]*) echo "make_sim_benchmark.sh: --val-radius is a number of metres" >&2; exit 2 ;; esac
awk -v r="$FOREST_GROUND_RATE" 'BEGIN { exit !(r ~ /^([0-9]+\.?[0-9]*|\.[0-9]+)$/ && r + 0 > 0) }' ||
  { echo "make_sim_benchmark.sh: --forest-ground-rate is a positive number of Hz" >&2; exit 2; }
OUT=$(realpath -m "$OUT")

tool() { if [ -n "$BIN" ]; then echo "$BIN/$1"; else command -v "$1" || echo "$1"; fi; }
SIMULATE=$(tool pcl_hfl_simulate)
DATASET=$(tool pcl_hfl_dataset)
need() {
  if [ "$DRY" = 0 ] && ! [ -x "$1" ] && ! command -v "$1" >/dev/null 2>&1; then
    echo "make_sim_benchmark.sh: $(basename "$1") not found (build it, or give --bin DIR)" >&2
    exit 2
  fi
}
need "$SIMULATE"
[ "$SIMULATE_ONLY" = 1 ] || need "$DATASET"

B="$OUT/benchmark"
# Runs one step, logging to OUT/logs/<name>.log and its wall time to OUT/logs/times.tsv; a step that finished before
# (OUT/benchmark/.done/<name>) is skipped; stops the script with exit 1 when it fails.
step() {
  local name=$1; shift
  if [ "$DRY" = 1 ]; then printf '%q ' "$@"; echo; return 0; fi
  if [ -f "$B/.done/$name" ]; then echo "make_sim_benchmark.sh: $name (done before)" >&2; return 0; fi
  mkdir -p "$OUT/logs" "$B/.done"
  echo "make_sim_benchmark.sh: $name" >&2
  local start=$SECONDS
  if ! "$@" >"$OUT/logs/$name.log" 2>&1; then
    echo "make_sim_benchmark.sh: step '$name' failed, see $OUT/logs/$name.log" >&2
    exit 1
  fi
  printf '%s\t%d\n' "$name" $((SECONDS - start)) >>"$OUT/logs/times.tsv"
  touch "$B/.done/$name"
}

IFS=, read -r -a world_list <<<"$WORLDS"
for w in "${world_list[@]}"; do
  kind=${w%%:*}; seed=${w#*:}
  if [ -z "$kind" ] || [ -z "$seed" ] || [ "$kind" = "$w" ]; then
    echo "make_sim_benchmark.sh: world '$w' is not kind:seed" >&2; exit 2
  fi
  dir="$OUT/worlds/${kind}_$seed"
  if [ -f "$dir/world.json" ]; then echo "make_sim_benchmark.sh: keeping $dir" >&2; continue; fi
  # shellcheck disable=SC2086  # --simulate-args is split into words on purpose
  step "simulate_${kind}_$seed" "$SIMULATE" -o "$dir" --scale "$SCALE" --kind "$kind" --seed "$seed" \
    --threads "$THREADS" -q $SIM_ARGS
done
[ "$SIMULATE_ONLY" = 1 ] && exit 0

# The test regions of truth/test_regions.csv (region,xmin,ymin,xmax,ymax) as pcl_hfl_dataset regions.
test_regions() {
  awk -F, 'NR > 1 && NF >= 5 { printf "box,%s,%s,%s,%s\n", $2, $3, $4, $5 }' "$1"
}
# One validation disc of radius R on the first ground run: among its submaps whose disc of R + 30 m (the split's
# buffer) stays clear of every test box, the middle one (in time) is the centre. Prints nothing when none qualifies.
val_region() {
  local tests=$1 submaps=$2 radius=$3
  awk -F, -v r="$radius" '
    FNR == 1 && FILENAME == ARGV[1] { next }
    FILENAME == ARGV[1] { n++; x0[n] = $2; y0[n] = $3; x1[n] = $4; y1[n] = $5; next }
    FNR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
    {
      x = $col["x"]; y = $col["y"]; ok = 1
      for (k = 1; k <= n; k++) {
        dx = (x < x0[k]) ? x0[k] - x : (x > x1[k] ? x - x1[k] : 0)
        dy = (y < y0[k]) ? y0[k] - y : (y > y1[k] ? y - y1[k] : 0)
        if (dx * dx + dy * dy <= (r + 30) * (r + 30)) ok = 0
      }
      if (ok) { m++; cx[m] = x; cy[m] = y }
    }
    END { if (m > 0) { i = int((m + 1) / 2); printf "circle,%.3f,%.3f,%s\n", cx[i], cy[i], r } }' "$tests" "$submaps"
}
# The number of submaps of the manifests given that lie inside a box of the regions file (box,xmin,ymin,xmax,ymax).
inside_count() {
  local regions=$1; shift
  awk -F, 'FILENAME == ARGV[1] { n++; x0[n] = $2; y0[n] = $3; x1[n] = $4; y1[n] = $5; next }
    FNR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
    { for (k = 1; k <= n; k++) if ($col["x"] >= x0[k] && $col["x"] <= x1[k] && $col["y"] >= y0[k] && $col["y"] <= y1[k]) { c++; break } }
    END { print c + 0 }' "$regions" "$@"
}
# name,x,y,z,run,time of the clouds of the manifests given, each once (pcl_hfl_eval --metadata: the names are the
# absolute cloud paths the splits write, so describe the clouds by those paths).
metadata() {
  awk -F, 'BEGIN { print "name,x,y,z,run,time" }
    FNR == 1 { delete col; for (i = 1; i <= NF; i++) col[$i] = i; next }
    !seen[$col["file"]]++ {
      print $col["file"] "," $col["x"] "," $col["y"] "," $col["z"] "," $col["run"] "," (("time" in col) ? $col["time"] : "") }' "$@"
}

SUB=(--radius 30 --voxel 0.8 --pnv-normalize --cloth-resolution 1.0 --rigidness 2 --class-threshold 0.5 \
     --threads "$THREADS" --resume)
[ "$DRY" = 1 ] || mkdir -p "$B/regions" "$B/meta" "$B/pickles"
train_parts=()
for w in "${world_list[@]}"; do
  kind=${w%%:*}; seed=${w#*:}
  name="${kind}_$seed"
  dir="$OUT/worlds/$name"
  # Forests: CS-Wild-Places' 2 s of scans every 2 s (a walker's 2.6 m; --forest-ground-rate). Towns are driven at
  # 8 m/s: a submap every 5 m from 1 s of scans, and a lower point floor (--urban-min-points).
  floor=4096 sampling=(--rate "$FOREST_GROUND_RATE" --window 2)
  [ "$kind" = urban ] && floor=$URBAN_MIN_POINTS sampling=(--every-metres 5 --window 1)
  ground_manifests=(); ground_runs=()
  if [ "$DRY" = 1 ]; then runs=(run_a run_b); else
    runs=(); for r in "$dir"/runs/*/; do [ -d "$r" ] && runs+=("$(basename "$r")"); done
    [ ${#runs[@]} -gt 0 ] ||
      { echo "make_sim_benchmark.sh: $dir/runs has no ground run (a world simulated elsewhere, or its runs deleted)" >&2; exit 1; }
  fi
  for run in "${runs[@]}"; do
    step "submaps_ground_${name}_$run" "$DATASET" submaps ground "$dir/runs/$run" "${sampling[@]}" \
      --run "${name}_$run" "${SUB[@]}" --min-points "$floor" --output "$B/submaps/$name/$run"
    # A sensor that never gathers the point floor (a forward-looking Livox at 1 Hz) gives no submap: left out.
    if [ "$DRY" = 0 ] && [ "$(tail -n +2 "$B/submaps/$name/$run/submaps.csv" | grep -c .)" = 0 ]; then
      echo "make_sim_benchmark.sh: $name: $run gave no submap of $floor points or more: left out" >&2
      continue
    fi
    ground_manifests+=("$B/submaps/$name/$run/submaps.csv"); ground_runs+=("${name}_$run")
  done
  step "submaps_aerial_$name" "$DATASET" submaps aerial --tiles "$dir/aerial/tiles.csv" --spacing 10 \
    --run "${name}_aerial" "${SUB[@]}" --min-points "$floor" --output "$B/submaps/$name/aerial"
  all_manifests=("${ground_manifests[@]}" "$B/submaps/$name/aerial/submaps.csv")

  tests="$B/regions/${name}_test.txt"; vals="$B/regions/${name}_val.txt"
  val_opt=()
  if [ "$DRY" = 0 ]; then
    test_regions "$dir/truth/test_regions.csv" >"$tests"
    : >"$vals"
    if [ "$VAL_RADIUS" != 0 ]; then
      val_region "$dir/truth/test_regions.csv" "${ground_manifests[0]}" "$VAL_RADIUS" >"$vals"
      if [ -s "$vals" ]; then val_opt=(--val-regions "$vals"); else
        echo "make_sim_benchmark.sh: $name: no place for a ${VAL_RADIUS} m validation disc, no validation split" >&2
      fi
    fi
  fi
  g_runs=$(IFS=,; echo "${ground_runs[*]}")
  queries=1
  [ "$DRY" = 1 ] || queries=$(inside_count "$tests" "${ground_manifests[@]}")
  if [ "$queries" = 0 ]; then
    # No ground run enters a test region (tiny towns): the world only trains. The split still needs queries, so the
    # aerial run stands in for them; only its train.csv is used.
    echo "make_sim_benchmark.sh: $name: no ground submap inside a test region: training clouds only" >&2
    step "split_$name" "$DATASET" split "${all_manifests[@]}" --database-runs "${name}_aerial" \
      --query-runs "${name}_aerial" --test-regions "$tests" "${val_opt[@]}" --output-dir "$B/splits/$name"
    step "pickles_$name" "$DATASET" pickles --train "$B/splits/$name/train.csv" --dataset-root "$B" --prefix "$name" \
      --pos-dist 15 --neg-dist 60 --output-dir "$B/pickles"
    train_parts+=("$B/splits/$name/train.csv")
    continue
  fi
  step "split_$name" "$DATASET" split "${all_manifests[@]}" --database-runs "${name}_aerial" --database-whole-runs \
    --test-regions "$tests" "${val_opt[@]}" --output-dir "$B/splits/$name"
  step "split_${name}_g2g" "$DATASET" split "${ground_manifests[@]}" --database-runs "$g_runs" --query-runs "$g_runs" \
    --test-regions "$tests" --output-dir "$B/splits/${name}_g2g"
  step "pickles_$name" "$DATASET" pickles --train "$B/splits/$name/train.csv" --database "$B/splits/$name/database.csv" \
    --queries "$B/splits/$name/queries.csv" --dataset-root "$B" --prefix "$name" --pos-dist 15 --neg-dist 60 \
    --eval-threshold 30 --output-dir "$B/pickles"
  step "pickles_${name}_g2g" "$DATASET" pickles --database "$B/splits/${name}_g2g/database.csv" \
    --queries "$B/splits/${name}_g2g/queries.csv" --dataset-root "$B" --prefix "${name}_g2g" --eval-threshold 30 \
    --output-dir "$B/pickles"
  [ "$DRY" = 1 ] || metadata "$B/splits/$name/database.csv" "$B/splits/$name/queries.csv" \
    "$B/splits/${name}_g2g/database.csv" >"$B/meta/$name.csv"
  train_parts+=("$B/splits/$name/train.csv")
done

# One training manifest: world k shifted by k * 10 km in x (positions only; the clouds are in their submap frames);
# aerial training clouds (clouds/aerial_<i>_<j>.pcd, centre (i, j) * 10 m) kept where i and j are multiples of
# --train-aerial-spacing / 10.
if [ "$DRY" = 1 ]; then echo "# merge ${train_parts[*]} -> $B/train.csv (world k: x + k * 10000)"; exit 0; fi
awk -F, -v OFS=, -v step=$((TRAIN_AERIAL_SPACING / 10)) '
  function mod(a, b) { return ((a % b) + b) % b }
  FNR == 1 { k = files++; delete col; for (i = 1; i <= NF; i++) col[$i] = i; if (k == 0) print; next }
  step > 1 && $col["split"] == "train" && match($col["file"], /\/aerial_-?[0-9]+_-?[0-9]+\.pcd$/) {
    n = split(substr($col["file"], RSTART + 8, RLENGTH - 12), ij, "_")
    if (mod(ij[1], step) != 0 || mod(ij[2], step) != 0) next
  }
  { $col["x"] = sprintf("%.3f", $col["x"] + 10000 * k); print }' "${train_parts[@]}" >"$B/train.csv.tmp" &&
  mv "$B/train.csv.tmp" "$B/train.csv"
awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "split") c = i; next } { n[$c]++ } END { for (s in n) printf "make_sim_benchmark.sh: train.csv: %d %s\n", n[s], s }' \
  "$B/train.csv" >&2
echo "make_sim_benchmark.sh: benchmark in $B" >&2
