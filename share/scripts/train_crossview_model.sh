#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# train_crossview_model.sh: a ground-to-aerial (cross-view) HOTFormerLoc trained on the simulated benchmark's own
# format (aggregated ground submaps and aerial submaps, CSF ground removal, 0.8 m voxels, PointNetVLAD
# normalization: the CS-Wild-Places format), with positives across the views only. Long and resumable: re-running
# `train` continues from RUN/latest.ckpt. Modelled on train_default_model.sh (models/README.md has the attempts whose
# failure this recipe answers).
set -u -o pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: train_crossview_model.sh --data DIR [--run DIR] [options] COMMAND...

Commands (in order; `all` runs them all):
  data      share/scripts/make_sim_benchmark.sh over the training and the evaluation worlds into DATA/ (worlds,
            benchmark, pickles), then the cross-view training manifest DATA/crossview/train.csv from the training
            worlds only: their train and val clouds (outside the test regions), world k shifted by k * 10 km in x,
            runs renamed to `ground` and `aerial` (so that --skip-same-run keeps cross-view positives only and
            --val-skip-same-run validates ground against aerial and aerial against ground), aerial training clouds
            kept within --aerial-near m of a ground training cloud (the others can have no cross-view positive)
  train     pcl_hfl_train on DATA/crossview/train.csv into RUN/ (continues from RUN/latest.ckpt when it exists;
            log in RUN/train.log, every validation in RUN/training_log.csv)
  export    the mean of the run's last four e<N>.ckpt (or --checkpoint: one, or the mean of several) ->
            RUN/model/crossview.pth (official .pth layout) + crossview.cfg
  evaluate  describe the test clouds of every --eval-worlds world (worlds not trained on by default) with the
            exported model (or --checkpoint FILE: that checkpoint alone; --random-weights: the same network
            untrained, seed 0) and score them with pcl_hfl_eval on the benchmark's official pickles: ground to aerial
            (every aerial submap of the world as the database, the ground submaps in its test regions as queries,
            30 m) and ground to ground; AR@1 / AR@1% / MRR into RUN/eval/<model>/
  validate  the validation clouds of DATA/crossview/train.csv (each training world's validation disc, never
            trained on) with the model as evaluate picks it, every cloud turned by a seeded yaw (--yaw-seed 7: the
            views' headings are unrelated), scored with pcl_hfl_eval --metadata, 30 m, ground against aerial and
            aerial against ground: RUN/validate/<model>/val.txt. Compare runs on one DATA (one set of clouds)
  all       data train export evaluate

Options:
  --data DIR          benchmark folder (required): DATA/worlds, DATA/benchmark, DATA/crossview
  --run DIR           training folder (required for train, export, evaluate): checkpoints, training_log.csv,
                      train.log, model/, eval/
  --train-worlds LIST worlds trained on (default forest:1,forest:2,forest:3,forest:4)
  --eval-worlds LIST  worlds never trained on, simulated by `data` and scored by `evaluate` (default
                      forest:5,forest:6; '' to simulate the training worlds only, so that training can start)
  --scale S           tiny | standard (default tiny, with --simulate-args' size and routes)
  --simulate-args A   extra pcl_hfl_simulate options (default "--size 350 --runs 3 --route-length 600
                      --frame-stride 2 --aerial-stride 8 --scanners vlp16:handheld,vlp32c:backpack": 350 m forests,
                      three 600 m walks with upright lidars at 5 Hz (10 scans per 2 s submap; at the presets' 1 Hz
                      half the ground submaps miss the 4096-point floor), the standard aerial density)
  --ground-rate HZ    ground submaps per second of walk (default 0.5, the benchmark's; make_sim_benchmark.sh
                      --forest-ground-rate): 1 doubles the ground training clouds with overlapping windows
  --val-radius M      radius of each world's validation disc (default 40; a 60 m disc finds no room in most
                      350 m worlds)
  --aerial-near M     aerial training clouds within M m of a ground training cloud only (default 30; 0: all)
  --train-config FILE the structure to train and its preprocessing (default share/training/compact.cfg;
                      share/training/crossview.cfg: the same network on each cloud's lowest 0.15 units)
  --init-weights FILE start the training from these weights (a .ckpt or .pth of --train-config's network)
                      instead of from scratch; ignored once RUN/latest.ckpt exists
  --warmup-epochs N   learning-rate warm-up epochs (default 5; 0 for a fine-tuning)
  --epochs N          training epochs (default 300; raise it and re-run train to go on)
  --milestones LIST   epochs (after the warm-up) after which the learning rate falls x0.1 (default 250)
  --batch-size N      clouds per step (default 32, sub-batches of 16)
  --val-every N       validate (and keep e<N>.ckpt) every N epochs (default 5)
  --checkpoint LIST   export: one checkpoint or several of one run (their mean); evaluate: one checkpoint
  --random-weights    evaluate the untrained network of --train-config (seed 0) instead of the model
  --threads N         threads (default 1: on 2 shared cores one training thread ran faster than two)
  --no-jemalloc       train with glibc's allocator (default: LD_PRELOAD jemalloc when libjemalloc.so.2 is
                      installed; with glibc the trainer's RSS grew ~100 MiB per epoch on these clouds, 0.6 -> 2.4 GB
                      in 14 epochs; docs/training.md "Memory over long runs")
  --bin DIR           the pcl_hfl_* tools (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Training runs in the foreground; to keep it alive after logging out (kill it at any time, run the same command
again to continue from RUN/latest.ckpt):
  setsid nohup nice -n 19 ionice -c3 share/scripts/train_crossview_model.sh --data DATA --run RUN train \
      > RUN/nohup.out 2>&1 &
EOF_USAGE
}

HERE=$(cd "$(dirname "$0")/../.." && pwd)
DATA=
RUN=
TRAIN_WORLDS=forest:1,forest:2,forest:3,forest:4
EVAL_WORLDS=forest:5,forest:6
SCALE=tiny
SIM_ARGS="--size 350 --runs 3 --route-length 600 --frame-stride 2 --aerial-stride 8 --scanners vlp16:handheld,vlp32c:backpack"
VAL_RADIUS=40
GROUND_RATE=0.5
AERIAL_NEAR=30
TRAIN_CONFIG="$HERE/share/training/compact.cfg"
EPOCHS=300
MILESTONES=250
WARMUP=5
INIT_WEIGHTS=
BATCH=32
VAL_EVERY=5
CHECKPOINT=
RANDOM_WEIGHTS=0
THREADS=1
JEMALLOC=1
BIN=${PCL_HFL_BIN:-}
COMMANDS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --data) DATA=${2:?--data needs a folder}; shift 2 ;;
    --run) RUN=${2:?--run needs a folder}; shift 2 ;;
    --train-worlds) TRAIN_WORLDS=${2:?}; shift 2 ;;
    --ground-rate) GROUND_RATE=${2:?}; shift 2 ;;
    --eval-worlds) EVAL_WORLDS=${2?}; shift 2 ;;
    --scale) SCALE=${2:?}; shift 2 ;;
    --simulate-args) SIM_ARGS=${2?}; shift 2 ;;
    --val-radius) VAL_RADIUS=${2:?}; shift 2 ;;
    --aerial-near) AERIAL_NEAR=${2:?}; shift 2 ;;
    --train-config) TRAIN_CONFIG=${2:?}; shift 2 ;;
    --init-weights) INIT_WEIGHTS=${2:?}; shift 2 ;;
    --warmup-epochs) WARMUP=${2:?}; shift 2 ;;
    --epochs) EPOCHS=${2:?}; shift 2 ;;
    --milestones) MILESTONES=${2:?}; shift 2 ;;
    --batch-size) BATCH=${2:?}; shift 2 ;;
    --val-every) VAL_EVERY=${2:?}; shift 2 ;;
    --checkpoint) CHECKPOINT=${2:?}; shift 2 ;;
    --random-weights) RANDOM_WEIGHTS=1; shift ;;
    --threads) THREADS=${2:?}; shift 2 ;;
    --no-jemalloc) JEMALLOC=0; shift ;;
    --bin) BIN=${2:?}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    data|train|export|evaluate|validate) COMMANDS+=("$1"); shift ;;
    all) COMMANDS+=(data train export evaluate); shift ;;
    *) echo "train_crossview_model.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ ${#COMMANDS[@]} -gt 0 ] || { usage >&2; exit 2; }
[ -n "$DATA" ] || { echo "train_crossview_model.sh: --data DIR is required (see --help)" >&2; exit 2; }
for c in "${COMMANDS[@]}"; do
  if [ "$c" != data ] && [ -z "$RUN" ]; then
    echo "train_crossview_model.sh: $c needs --run DIR (see --help)" >&2; exit 2
  fi
done
DATA=$(realpath -m "$DATA")
[ -n "$RUN" ] && RUN=$(realpath -m "$RUN")
tool() { if [ -n "$BIN" ]; then echo "$BIN/$1"; else command -v "$1" || echo "$1"; fi; }
# shellcheck source=lib/score_benchmark.sh
. "$(dirname "$0")/lib/score_benchmark.sh" || exit 1
B="$DATA/benchmark"
X="$DATA/crossview"
IFS=, read -r -a train_list <<<"$TRAIN_WORLDS"
IFS=, read -r -a eval_list <<<"$EVAL_WORLDS"
wname() { echo "${1%%:*}_${1#*:}"; }

# The recipe (models/README.md: the earlier attempts trained with aerial clouds among mostly same-view positives
# and never learnt the cross-view match). From scratch, on the benchmark's format, the official CS-Wild-Places
# distances (positives < 15 m, non-negatives < 60 m), but positives across the views only (--skip-same-run over the
# runs `ground` and `aerial`): every pair of a batch is a ground submap and an aerial submap of one place, and the
# loss ranks it above the same-view clouds of other places. Validation: each world's validation disc, ground
# queries against the aerial clouds and aerial against ground (--val-skip-same-run), true positive within 30 m (the
# benchmark's evaluation threshold), each query turned by a fixed random yaw (the views' headings are unrelated).
TRAIN_OPTS=(--batch-size "$BATCH" --batch-split-size 16 --lr 1e-3 --warmup-epochs "$WARMUP" --milestones "$MILESTONES"
            --pos-dist 15 --neg-dist 60 --skip-same-run --eval-dist 30 --val-skip-same-run --val-rotate-queries
            --val-every "$VAL_EVERY" --save-every "$VAL_EVERY" --seed 42)

do_data() {
  local args=(--scale "$SCALE" --worlds "$TRAIN_WORLDS${EVAL_WORLDS:+,$EVAL_WORLDS}" --threads "$THREADS"
              --val-radius "$VAL_RADIUS" --forest-ground-rate "$GROUND_RATE")
  [ -n "$BIN" ] && args+=(--bin "$BIN")
  [ -n "$SIM_ARGS" ] && args+=(--simulate-args "$SIM_ARGS")
  "$HERE/share/scripts/make_sim_benchmark.sh" "${args[@]}" "$DATA" || return 1
  mkdir -p "$X" || return 1
  local parts=() w name
  for w in "${train_list[@]}"; do
    name=$(wname "$w")
    [ -f "$B/splits/$name/train.csv" ] || { echo "train_crossview_model.sh: $B/splits/$name/train.csv missing" >&2; return 1; }
    parts+=("$B/splits/$name/train.csv")
  done
  # Pass 1 (each world's file read twice: FNR == NR per file is tracked by `pass`): the ground training positions.
  # Pass 2: the rows, runs renamed, x shifted, far aerial training clouds left out.
  local files=() p
  for p in "${parts[@]}"; do files+=("$p" "$p"); done
  awk -F, -v OFS=, -v near="$AERIAL_NEAR" '
    FNR == 1 { f++; k = int((f - 1) / 2); pass = (f - 1) % 2; delete col; for (i = 1; i <= NF; i++) col[$i] = i
               if (f == 2) print; if (pass == 0) n = 0; next }
    { aerial = ($col["run"] ~ /_aerial$/) }
    pass == 0 { if (!aerial && $col["split"] != "val") { n++; gx[n] = $col["x"]; gy[n] = $col["y"] } next }
    {
      if (aerial && near > 0 && $col["split"] != "val") {
        keep = 0
        for (i = 1; i <= n && !keep; i++) { dx = $col["x"] - gx[i]; dy = $col["y"] - gy[i]; if (dx * dx + dy * dy <= near * near) keep = 1 }
        if (!keep) { dropped++; next }
      }
      $col["run"] = aerial ? "aerial" : "ground"
      $col["x"] = sprintf("%.3f", $col["x"] + 10000 * k)
      print
    }
    END { printf "train_crossview_model.sh: %d aerial training clouds farther than %s m from every ground training cloud left out\n", dropped, near > "/dev/stderr" }' \
    "${files[@]}" >"$X/train.csv.tmp" && mv "$X/train.csv.tmp" "$X/train.csv" || return 1
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next } { n[$col["split"] " " $col["run"]]++ }
    END { for (s in n) printf "train_crossview_model.sh: %s: %d %s\n", FILENAME, n[s], s }' "$X/train.csv" | sort >&2
}

do_train() {
  [ -f "$X/train.csv" ] || { echo "train_crossview_model.sh: $X/train.csv missing (run data first)" >&2; return 1; }
  mkdir -p "$RUN" || return 1
  local resume=()
  if [ -f "$RUN/latest.ckpt" ]; then
    resume=(--resume "$RUN/latest.ckpt")
  elif [ -n "$INIT_WEIGHTS" ]; then
    resume=(--weights "$INIT_WEIGHTS")
  fi
  local preload=() lib
  if [ "$JEMALLOC" = 1 ]; then
    for lib in /usr/lib/x86_64-linux-gnu/libjemalloc.so.2 /usr/lib/libjemalloc.so.2 /usr/lib64/libjemalloc.so.2; do
      [ -f "$lib" ] && { preload=(env "LD_PRELOAD=$lib${LD_PRELOAD:+:$LD_PRELOAD}"); break; }
    done
  fi
  echo "train_crossview_model.sh: $(date -Is) training into $RUN ${resume[*]} ${preload[*]:1} (log $RUN/train.log)" | tee -a "$RUN/train.log" >&2
  "${preload[@]}" "$(tool pcl_hfl_train)" --model-config "$TRAIN_CONFIG" --manifest "$X/train.csv" --output-dir "$RUN" \
    --epochs "$EPOCHS" "${TRAIN_OPTS[@]}" --threads "$THREADS" --quiet "${resume[@]}" >>"$RUN/train.log" 2>&1
}

do_export() {
  local M="$RUN/model" ckpts ckpt
  if [ -n "$CHECKPOINT" ]; then
    IFS=, read -r -a ckpts <<<"$CHECKPOINT"
  else
    mapfile -t ckpts < <(ls "$RUN"/e*.ckpt 2>/dev/null | sort -V | tail -n 4)
    [ ${#ckpts[@]} -gt 0 ] || { echo "train_crossview_model.sh: $RUN has no e<N>.ckpt to export" >&2; return 1; }
  fi
  mkdir -p "$M" || return 1
  "$HERE/share/scripts/export_weights.sh" ${BIN:+--bin "$BIN"} "$TRAIN_CONFIG" "$M/crossview.pth" "${ckpts[@]}" || return 1
  ckpt=$(for c in "${ckpts[@]}"; do basename "$c"; done | paste -sd' ')
  {
    echo "# A cross-view (ground-to-aerial) HOTFormerLoc trained on the simulated benchmark's submaps"
    echo "# (share/scripts/train_crossview_model.sh export from $ckpt${ckpts[1]:+ (their mean)} of $RUN)."
    grep -v '^#' "$TRAIN_CONFIG"
    echo "weights=crossview.pth"
  } >"$M/crossview.cfg.tmp" || return 1
  [ "$(grep '^\[' "$M/crossview.cfg.tmp" | tail -1)" = "[INFERENCE]" ] ||
    { echo "train_crossview_model.sh: $TRAIN_CONFIG must end with its [INFERENCE] section" >&2; return 1; }
  mv "$M/crossview.cfg.tmp" "$M/crossview.cfg"
  echo "train_crossview_model.sh: wrote $M/crossview.pth and crossview.cfg" >&2
}

# The model of evaluate and validate: model=(tool options), tag=its results' folder name.
pick_model() {
  if [ "$RANDOM_WEIGHTS" = 1 ]; then
    model=(--model-config "$TRAIN_CONFIG" --random-weights --seed 0) tag=random
  elif [ -n "$CHECKPOINT" ]; then
    case "$CHECKPOINT" in *,*) echo "train_crossview_model.sh: evaluate takes one --checkpoint (export the mean first)" >&2; return 1 ;; esac
    model=(--model-config "$TRAIN_CONFIG" --weights "$CHECKPOINT") tag=$(basename "$CHECKPOINT" .ckpt)
  else
    [ -f "$RUN/model/crossview.cfg" ] || { echo "train_crossview_model.sh: no $RUN/model/crossview.cfg (run export)" >&2; return 1; }
    model=(--model-config "$RUN/model/crossview.cfg") tag=model
  fi
}

do_evaluate() {
  local model tag
  pick_model || return 1
  local E="$RUN/eval/$tag" w
  mkdir -p "$E" || return 1
  for w in "${eval_list[@]}"; do
    echo "== $(wname "$w") ($tag)"
    score_benchmark_world "$B" "$(wname "$w")" "$E" "$THREADS" "${model[@]}"
    case $? in 0 | 2) ;; *) return 1 ;; esac  # 2: a world without test clouds is skipped
  done
}

do_validate() {
  [ -f "$X/train.csv" ] || { echo "train_crossview_model.sh: $X/train.csv missing (run data first)" >&2; return 1; }
  local model tag
  pick_model || return 1
  local V="$RUN/validate/$tag"
  mkdir -p "$V" || return 1
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; print "name,x,y,z,run,time"; next }
    $col["split"] == "val" { print $col["file"] "," $col["x"] "," $col["y"] "," $col["z"] "," $col["run"] "," $col["time"] }' \
    "$X/train.csv" >"$V/val_meta.csv" || return 1
  tail -n +2 "$V/val_meta.csv" | cut -d, -f1 >"$V/val.list"
  [ -s "$V/val.list" ] || { echo "train_crossview_model.sh: $X/train.csv has no val clouds" >&2; return 1; }
  rm -f "$V/val.desc"  # --yaw-seed draws by input order: never a partial resume
  "$(tool pcl_hfl_describe)" "${model[@]}" --threads "$THREADS" --yaw-seed 7 --list "$V/val.list" --combine -q \
    "$V/val.desc" || return 1
  echo "== validation ($tag)"
  "$(tool pcl_hfl_eval)" --database "$V/val.desc" --queries "$V/val.desc" --metadata "$V/val_meta.csv" --threshold 30 \
    --csv "$V/val.csv" | tee "$V/val.txt"
}

for c in "${COMMANDS[@]}"; do
  echo "train_crossview_model.sh: == $c" >&2
  "do_$c" || { echo "train_crossview_model.sh: $c failed" >&2; exit 1; }
done
