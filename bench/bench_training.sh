#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Training throughput of pcl_hfl_train on the default structure (share/training/default.cfg, the shipped default
# model's network and inference settings) with the default model's recipe, on a small simulated manifest.
# Variants (builds, options) run alternately, repeat by repeat, so a noisy shared machine hits them alike; each run
# reports wall clouds/s of the training epochs (training_log.csv) and clouds per CPU second of the whole process.
set -euo pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: bench/bench_training.sh [options] --variant NAME=BIN_DIR[,ARGS] [--variant ...]
  --variant NAME=BIN_DIR[,ARGS]  a pcl_hfl_train build (the folder holding it) and extra training options, e.g.
                                 --variant after=build --variant serial=build,--serial-loading
  --data DIR         the benchmark data (made there when DIR/train.csv is missing: a tiny simulated forest, 4 runs,
                     168 single-scan 30 m submaps, every fifth one 'val'; needs pcl_hfl_simulate and
                     pcl_hfl_dataset in --tools)
  --tools DIR        where pcl_hfl_simulate / pcl_hfl_dataset are (default: the first variant's BIN_DIR)
  --epochs N         epochs per run (default 3; validation after the last)
  --threads LIST     comma-separated --threads values (default 1,2)
  --repeats R        runs of every variant and thread count (default 2)
  --out DIR          run folders and results.csv (default DATA/bench)
  -h, --help         this help
Example (before/after two builds of the repository):
  bench/bench_training.sh --data /tmp/trainbench --variant before=../base/build --variant after=build
EOF_USAGE
}

HERE=$(cd "$(dirname "$0")/.." && pwd)
DATA=
TOOLS=
OUT=
EPOCHS=3
THREADS=1,2
REPEATS=2
VARIANTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --variant) VARIANTS+=("${2:?}"); shift 2 ;;
    --data) DATA=${2:?}; shift 2 ;;
    --tools) TOOLS=${2:?}; shift 2 ;;
    --epochs) EPOCHS=${2:?}; shift 2 ;;
    --threads) THREADS=${2:?}; shift 2 ;;
    --repeats) REPEATS=${2:?}; shift 2 ;;
    --out) OUT=${2:?}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "bench_training.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ -n "$DATA" ] && [ ${#VARIANTS[@]} -gt 0 ] || { usage >&2; exit 2; }
first_bin=${VARIANTS[0]#*=}
TOOLS=${TOOLS:-${first_bin%%,*}}
OUT=${OUT:-$DATA/bench}

make_data() {
  local world="$DATA/forest1" run name
  mkdir -p "$DATA"
  [ -d "$world" ] || "$TOOLS/pcl_hfl_simulate" -o "$world" --scale tiny --kind forest --seed 1 --runs 4 --no-aerial \
    --no-realism --no-scan-labels --threads 1 -q
  for run in "$world"/runs/*/; do
    name=$(basename "$run")
    # The clouds of the default model's training (share/scripts/train_default_model.sh): single scans with their
    # ground, 0.4 m voxels, cut to 30 m.
    "$TOOLS/pcl_hfl_dataset" submaps ground "$run" --every-frame --window-frames 0 --keep-ground --voxel 0.4 \
      --radius 30 --min-points 1000 --run "$name" --threads 1 --resume --output "$DATA/submaps/$name" -q
  done
  awk -F, -v OFS=, 'FNR == 1 { if (NR == 1) print "file,x,y,z,run,split"; next }
    { dir = FILENAME; sub(/submaps\.csv$/, "", dir); n++; print dir $1, $2, $3, $4, $5, (n % 5 == 0 ? "val" : "train") }' \
    "$DATA"/submaps/*/submaps.csv >"$DATA/train.csv.tmp"
  sed -i "s|^$DATA/||" "$DATA/train.csv.tmp"
  mv "$DATA/train.csv.tmp" "$DATA/train.csv"
}
[ -f "$DATA/train.csv" ] || make_data
echo "bench_training.sh: $DATA/train.csv: $(grep -c ',train$' "$DATA/train.csv") train, $(grep -c ',val$' "$DATA/train.csv") val" >&2

# The default model's recipe (share/scripts/train_default_model.sh); the crop and the yaw alignment come with the config.
RECIPE=(--model-config "$HERE/share/training/default.cfg" --batch-size 32 --batch-split-size 16 --lr 1e-3
        --warmup-epochs 2 --pos-dist 10 --neg-dist 40 --eval-dist 10 --val-skip-same-run --val-rotate-queries
        --val-every "$EPOCHS" --save-every 1000 --seed 42 --epochs "$EPOCHS" --quiet)

mkdir -p "$OUT"
RESULTS="$OUT/results.csv"
echo "variant,threads,repeat,train_clouds,train_seconds,clouds_per_second,process_cpu_seconds,clouds_per_cpu_second,wall_seconds,last_loss,val_ar1" >"$RESULTS"
IFS=, read -r -a thread_list <<<"$THREADS"
for ((r = 1; r <= REPEATS; ++r)); do
  for th in "${thread_list[@]}"; do
    for v in "${VARIANTS[@]}"; do
      name=${v%%=*} spec=${v#*=}
      bin=${spec%%,*} extra=()
      [ "$spec" != "$bin" ] && IFS=, read -r -a extra <<<"${spec#*,}"
      dir="$OUT/${name}_t${th}_r$r"
      rm -rf "$dir"
      # CPU seconds of the whole process (startup, training, validation) from its rusage.
      /usr/bin/time -f "%U %S %e" -o "$dir.time" "$bin/pcl_hfl_train" "${RECIPE[@]}" --threads "$th" \
        --manifest "$DATA/train.csv" --output-dir "$dir" "${extra[@]}" >"$dir.log" 2>&1 ||
        { echo "bench_training.sh: $name failed, see $dir.log" >&2; exit 1; }
      read -r user sys wall <"$dir.time"
      awk -F, -v OFS=, -v name="$name" -v th="$th" -v r="$r" -v cpu="$(echo "$user + $sys" | bc)" -v wall="$wall" '
        NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
        $1 > 0 { clouds += $c["clouds"]; secs += $c["train_seconds"]; loss = $c["loss"]; ar1 = $c["val_ar1"] }
        END { printf "%s,%s,%s,%d,%.2f,%.2f,%.2f,%.2f,%.2f,%s,%s\n", name, th, r, clouds, secs, clouds / secs, cpu,
              clouds / cpu, wall, loss, ar1 }' "$dir/training_log.csv" | tee -a "$RESULTS"
    done
  done
done
echo "bench_training.sh: per variant and thread count, the median over the repeats:" >&2
for th in "${thread_list[@]}"; do
  for v in "${VARIANTS[@]}"; do
    name=${v%%=*}
    awk -F, -v name="$name" -v th="$th" '$1 == name && $2 == th { w[++n] = $6; c[n] = $8 }
      function median(a, n,   i, j, t) { for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (a[j] < a[i]) { t = a[i]; a[i] = a[j]; a[j] = t }
        return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2 }
      END { if (n) printf "  %-12s --threads %s: %6.2f clouds/s (wall, training epochs), %6.2f clouds per CPU s (whole process), %d runs\n",
            name, th, median(w, n), median(c, n), n }' "$RESULTS" >&2
  done
done
