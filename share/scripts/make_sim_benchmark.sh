#!/usr/bin/env bash
# make_sim_benchmark.sh: one command from nothing to a CS-Wild-Places-like benchmark of simulated forests and towns.
# Simulates each world with pcl_hfl_simulate, then cuts and post-processes it with pcl_hfl_dataset.
set -u -o pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: make_sim_benchmark.sh [options] OUT

Simulates the worlds (default: forest seeds 1-3, urban seeds 1-2) into OUT/worlds/<kind>_<seed>/, then turns them into
a CS-Wild-Places-like benchmark in OUT/benchmark/ with pcl_hfl_dataset: ground submaps (30 m, 2 s of scans every 2 s)
and aerial submaps (30 m, every 10 m), CSF ground removal, 0.8 m voxels, submaps with fewer than 4096 points dropped,
the worlds' test regions kept apart, official-layout pickles and our manifests.

Options:
  --scale S           tiny | standard (default standard)
  --worlds LIST       comma-separated kind:seed (default forest:1,forest:2,forest:3,urban:1,urban:2)
  --threads N         threads per pcl_hfl_simulate (default 0: all cores)
  --simulate-only     stop after the worlds (the dataset tool is not needed then)
  --dry-run           print the commands instead of running them
  --bin DIR           where the pcl_hfl_* tools are (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Exit status: 0 done; 1 a step failed (the step and its log are named; finished worlds are kept and reused on a
re-run); 2 bad usage or a missing tool.
Example:
  share/scripts/make_sim_benchmark.sh --scale tiny --worlds forest:1,urban:1 /tmp/simbench
  pcl_hfl_eval --database /tmp/simbench/benchmark/pickles/... (see docs/simulator.md)

Assumed pcl_hfl_dataset interface (the tool is being written; the lead reconciles the flags once it lands):
  pcl_hfl_dataset submaps --layout pcl-hfl-sim --source ground --window 2 --every 2 --radius 30 WORLD OUT
      one PCD per submap (map frame, centred on the submap pose), OUT/<run>/NNNNNN.pcd + OUT/<run>/positions.csv
  pcl_hfl_dataset submaps --layout pcl-hfl-sim --source aerial --grid 10 --radius 30 WORLD OUT
      aerial submaps on a 10 m grid over the tiles of WORLD/aerial/tiles.csv, OUT/aerial/NNNNNN.pcd + positions.csv
  pcl_hfl_dataset ground --method csf --cloth-resolution 1.0 --rigidness 2 --class-threshold 0.5 --slope-smooth IN OUT
      keeps the non-ground points of every PCD below IN (same relative paths below OUT)
  pcl_hfl_dataset voxel --size 0.8 --min-points 4096 --normalise IN OUT
      Open3D-style 0.8 m voxels, the PointNetVLAD normalisation, submaps below 4096 points dropped
  pcl_hfl_dataset split --test-regions WORLD/truth/test_regions.csv --location NAME IN OUT
      marks each submap train or test by its position (ground queries inside the regions are test queries)
  pcl_hfl_dataset pickles --format cs-wild-places --eval-threshold 30 --positive 15 --non-negative 60 IN OUT
      CSWildPlaces_<location>_evaluation_{database,query}.pickle, training tuples, and our JSON manifests
EOF_USAGE
}

SCALE=standard
WORLDS=forest:1,forest:2,forest:3,urban:1,urban:2
THREADS=0
SIMULATE_ONLY=0
DRY=0
BIN=${PCL_HFL_BIN:-}
OUT=
while [ $# -gt 0 ]; do
  case "$1" in
    --scale) SCALE=${2:?--scale needs a value}; shift 2 ;;
    --worlds) WORLDS=${2:?--worlds needs a value}; shift 2 ;;
    --threads) THREADS=${2:?--threads needs a value}; shift 2 ;;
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

# Runs one step, logging to OUT/logs/<name>.log; stops the script with exit 1 when it fails.
step() {
  local name=$1; shift
  if [ "$DRY" = 1 ]; then printf '%q ' "$@"; echo; return 0; fi
  mkdir -p "$OUT/logs"
  echo "make_sim_benchmark.sh: $name" >&2
  if ! "$@" >"$OUT/logs/$name.log" 2>&1; then
    echo "make_sim_benchmark.sh: step '$name' failed, see $OUT/logs/$name.log" >&2
    exit 1
  fi
}

IFS=, read -r -a world_list <<<"$WORLDS"
for w in "${world_list[@]}"; do
  kind=${w%%:*}; seed=${w#*:}
  if [ -z "$kind" ] || [ -z "$seed" ] || [ "$kind" = "$w" ]; then
    echo "make_sim_benchmark.sh: world '$w' is not kind:seed" >&2; exit 2
  fi
  dir="$OUT/worlds/${kind}_$seed"
  if [ -f "$dir/world.json" ]; then echo "make_sim_benchmark.sh: keeping $dir" >&2; continue; fi
  step "simulate_${kind}_$seed" "$SIMULATE" -o "$dir" --scale "$SCALE" --kind "$kind" --seed "$seed" --threads "$THREADS" -q
done
[ "$SIMULATE_ONLY" = 1 ] && exit 0

B="$OUT/benchmark"
for w in "${world_list[@]}"; do
  kind=${w%%:*}; seed=${w#*:}
  name="${kind}_$seed"
  dir="$OUT/worlds/$name"
  step "submaps_ground_$name" "$DATASET" submaps --layout pcl-hfl-sim --source ground --window 2 --every 2 --radius 30 \
    "$dir" "$B/raw/$name"
  step "submaps_aerial_$name" "$DATASET" submaps --layout pcl-hfl-sim --source aerial --grid 10 --radius 30 \
    "$dir" "$B/raw/$name"
  step "ground_$name" "$DATASET" ground --method csf --cloth-resolution 1.0 --rigidness 2 --class-threshold 0.5 \
    --slope-smooth "$B/raw/$name" "$B/rmground/$name"
  step "voxel_$name" "$DATASET" voxel --size 0.8 --min-points 4096 --normalise "$B/rmground/$name" \
    "$B/postproc_voxel_0.80m_rmground_normalised/$name"
  step "split_$name" "$DATASET" split --test-regions "$dir/truth/test_regions.csv" --location "$name" \
    "$B/postproc_voxel_0.80m_rmground_normalised/$name" "$B/splits/$name"
done
step pickles "$DATASET" pickles --format cs-wild-places --eval-threshold 30 --positive 15 --non-negative 60 \
  "$B/splits" "$B/pickles"
[ "$DRY" = 1 ] || echo "make_sim_benchmark.sh: benchmark in $B" >&2
