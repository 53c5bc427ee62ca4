#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# train_default_model.sh: from nothing to the shipped default model (models/default.pth + models/default.cfg):
# the simulated benchmark, training with pcl_hfl_train (resumable), the export of the weights in the official .pth
# layout, and the evaluation on the simulated test regions. Every step can be re-run: it continues where it stopped.
set -u -o pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: train_default_model.sh --data DIR --run DIR [options] COMMAND...

Commands (in order; `all` runs them all):
  data      share/scripts/make_sim_benchmark.sh: the simulated worlds and the benchmark in DATA/benchmark (its
            test and validation regions, and the test sets the evaluate step scores)
  scans     the training clouds: single scans of every ground run, one every 3 m (--scan-spacing), with their
            ground (no CSF), 0.4 m voxels, 30 m, >= 1000 points, split by the benchmark's regions;
            DATA/scans/train.csv; and the same format's test sets: the scans inside the test regions, aerial discs
            on a 15 m grid
  train     pcl_hfl_train on DATA/scans/train.csv into RUN/ (continues from RUN/latest.ckpt when it exists):
            the clouds normalized by their bounding box, an octree of depth 7
  finetune  the trained network (the mean of RUN's last four e<N>.ckpt, or --weights FILE) trained further in the
            shipped preprocessing (normalized about the sensor, an octree of depth 8) for 20 epochs at lr 1e-4
            into RUN/finetune/ (continues from RUN/finetune/latest.ckpt)
  export    the mean of the last four e<N>.ckpt of RUN/finetune/ (of RUN/ when there is no fine-tuning; or
            --checkpoint: one, or the mean of several) -> OUT_MODELS/default.pth (official .pth layout) + default.cfg
  evaluate  describe every test cloud with the exported model; AR@1 / AR@1% / MRR per world, ground-to-aerial and
            ground-to-ground, into RUN/eval/: the benchmark's aggregated submaps, then the single-scan test sets
            (every ground run against every other, 10 m; the test-region scans against the world's aerial discs,
            15 m) into RUN/eval/scans/; then the real sequences of ../shared/data when they are there
            (share/scripts/eval_real_sequences.sh: HKU loop and MulRan held-out stretch) into RUN/eval/real.txt
  all       data scans train finetune export evaluate

Options:
  --data DIR          the working folder of the simulated data: worlds, DATA/benchmark, DATA/scans (required by
                      data, scans, evaluate, and by train and finetune without --manifest)
  --run DIR           training folder: checkpoints, training_log.csv, train.log, finetune/, eval/ (required by
                      train, finetune, export, evaluate)
  --models DIR        where export writes default.pth and default.cfg (default: models/ of this checkout)
  --train-config FILE the structure to train (default share/training/compact.cfg; trained with a 30 m crop)
  --config FILE       the shipped model's config, export copies it (default share/training/default.cfg: the same
                      structure, its inference settings: 30 m crop, yaw alignment, sensor-centred normalization,
                      octree depth 8)
  --weights FILE      finetune: start from these weights instead of the mean of RUN's last four checkpoints (e.g.
                      the previous default model)
  --manifest FILE     training manifest (default DATA/scans/train.csv)
  --worlds LIST       worlds of the benchmark (default forest:1,forest:2,forest:3,urban:1,urban:2)
  --scale S           tiny | standard (default standard)
  --simulate-args A   extra pcl_hfl_simulate options (default "--size 500 --route-length 800 --runs 4 --scanners
                      vlp16_spinning:handheld,vlp32c:backpack,livox_avia:handheld,vlp32c:vehicle": 500 m
                      worlds, four 800 m ground runs)
  --scan-spacing M    scans: one scan every M m of each ground run (default 3; the test sets are cut the same way)
  --epochs N          training epochs (default 45; finetune: 20)
  --milestones LIST   epochs (after the warm-up) after which the learning rate falls x0.1 (default 60: none
                      within the 45 epochs)
  --val-every N       validate every N epochs (default 5)
  --eval-worlds LIST  worlds the evaluate step describes (default: --worlds; each is ~2,800 clouds)
  --eval-model ARGS   the model the evaluate step describes with, as pcl_hfl_describe options (default
                      "--model-config OUT_MODELS/default.cfg"; e.g. "--model-config share/training/default.cfg
                      --random-weights --seed 0" for the untrained network, or "--model-config CFG --weights W")
  --checkpoint LIST   checkpoint to export, or comma-separated checkpoints of one run whose mean is exported
                      (pcl_hfl_train --average; default: the run's last four e<N>.ckpt, saved every 5 epochs:
                      e30-e45 of the default 45 epochs, the shipped model)
  --threads N         threads (default 1: on 2 cores, one training thread ran faster than two)
  --bin DIR           the pcl_hfl_* tools (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Example (the shipped default model, from nothing; DATA and RUN are any folders of yours):
  share/scripts/train_default_model.sh --data sim --run train-default all

Training runs in the foreground; to keep it alive after logging out:
  nohup nice -n 19 share/scripts/train_default_model.sh --data sim --run train-default train >/dev/null 2>&1 &
  (its log is RUN/train.log; kill it at any time and run the same command again to continue)
EOF_USAGE
}

HERE=$(cd "$(dirname "$0")/../.." && pwd)
DATA=
RUN=
MODELS="$HERE/models"
CONFIG="$HERE/share/training/default.cfg"
TRAIN_CONFIG="$HERE/share/training/compact.cfg"
WORLDS=forest:1,forest:2,forest:3,urban:1,urban:2
SCALE=standard
SIM_ARGS="--size 500 --route-length 800 --runs 4 --scanners vlp16_spinning:handheld,vlp32c:backpack,livox_avia:handheld,vlp32c:vehicle"
EPOCHS=45
SCAN_SPACING=3
MANIFEST=
VAL_EVERY=5
MILESTONES=60
CHECKPOINT=
WEIGHTS=
FT_EPOCHS=20
EVAL_WORLDS=
EVAL_MODEL=
THREADS=1
BIN=${PCL_HFL_BIN:-}
COMMANDS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --data) DATA=${2:?}; shift 2 ;;
    --run) RUN=${2:?}; shift 2 ;;
    --models) MODELS=${2:?}; shift 2 ;;
    --config) CONFIG=${2:?}; shift 2 ;;
    --train-config) TRAIN_CONFIG=${2:?}; shift 2 ;;
    --worlds) WORLDS=${2:?}; shift 2 ;;
    --scale) SCALE=${2:?}; shift 2 ;;
    --simulate-args) SIM_ARGS=${2?}; shift 2 ;;
    --epochs) EPOCHS=${2:?}; FT_EPOCHS=$2; shift 2 ;;
    --weights) WEIGHTS=${2:?}; shift 2 ;;
    --scan-spacing) SCAN_SPACING=${2:?}; shift 2 ;;
    --manifest) MANIFEST=${2:?}; shift 2 ;;
    --val-every) VAL_EVERY=${2:?}; shift 2 ;;
    --milestones) MILESTONES=${2:?}; shift 2 ;;
    --eval-worlds) EVAL_WORLDS=${2:?}; shift 2 ;;
    --eval-model) EVAL_MODEL=${2:?--eval-model needs pcl_hfl_describe options}; shift 2 ;;
    --checkpoint) CHECKPOINT=${2:?}; shift 2 ;;
    --threads) THREADS=${2:?}; shift 2 ;;
    --bin) BIN=${2:?}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    data|scans|train|finetune|export|evaluate) COMMANDS+=("$1"); shift ;;
    all) COMMANDS+=(data scans train finetune export evaluate); shift ;;
    *) echo "train_default_model.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ ${#COMMANDS[@]} -gt 0 ] || { usage >&2; exit 2; }
for c in "${COMMANDS[@]}"; do
  case "$c" in
    data|scans|evaluate) [ -n "$DATA" ] || { echo "train_default_model.sh: $c needs --data DIR (see --help)" >&2; exit 2; } ;;
  esac
  case "$c" in
    train|finetune|export|evaluate) [ -n "$RUN" ] || { echo "train_default_model.sh: $c needs --run DIR (see --help)" >&2; exit 2; } ;;
  esac
  case "$c" in train|finetune) ;; *) continue ;; esac
  [ -z "$DATA" ] && [ -z "$MANIFEST" ] &&
    { echo "train_default_model.sh: $c needs --data DIR or --manifest FILE (see --help)" >&2; exit 2; }
done
tool() { if [ -n "$BIN" ]; then echo "$BIN/$1"; else command -v "$1" || echo "$1"; fi; }
# shellcheck source=lib/score_benchmark.sh
. "$(dirname "$0")/lib/score_benchmark.sh" || exit 1
B="$DATA/benchmark"
IFS=, read -r -a world_list <<<"$WORLDS"

S="$DATA/scans"

# The recipe (models/README.md, "Training data and recipe"): the clouds the tools see (single scans with their ground, cut to 30 m),
# batches of 32 in sub-batches of 16, Adam lr 1e-3 after 2 warm-up epochs, positives < 10 m, non-negatives < 40 m;
# validation on each world's validation disc, other runs only, true positive within 10 m, each query turned by a
# fixed random yaw.
TRAIN_OPTS=(--crop-radius 30 --batch-size 32 --batch-split-size 16 --lr 1e-3 --warmup-epochs 2 --milestones "$MILESTONES"
            --pos-dist 10 --neg-dist 40 --eval-dist 10 --val-skip-same-run --val-rotate-queries --val-every "$VAL_EVERY"
            --save-every 5 --seed 42)

do_data() {
  local args=(--scale "$SCALE" --worlds "$WORLDS" --threads "$THREADS")
  [ -n "$BIN" ] && args+=(--bin "$BIN")
  [ -n "$SIM_ARGS" ] && args+=(--simulate-args "$SIM_ARGS")
  "$HERE/share/scripts/make_sim_benchmark.sh" "${args[@]}" "$DATA"
}

do_scans() {
  local parts=() w name run_dir run
  mkdir -p "$S/logs" || return 1
  for w in "${world_list[@]}"; do
    name="${w%%:*}_${w#*:}"
    [ -f "$B/regions/${name}_test.txt" ] || { echo "train_default_model.sh: $name has no regions (run data first)" >&2; return 1; }
    local manifests=()
    for run_dir in "$DATA/worlds/$name/runs"/*/; do
      run=$(basename "$run_dir")
      "$(tool pcl_hfl_dataset)" submaps ground "$run_dir" --every-metres "$SCAN_SPACING" --window-frames 0 --keep-ground --voxel 0.4 \
        --radius 30 --min-points 1000 --run "${name}_$run" --threads "$THREADS" --resume \
        --output "$S/submaps/$name/$run" >"$S/logs/submaps_${name}_$run.log" 2>&1 ||
        { echo "train_default_model.sh: cutting $run_dir failed, see $S/logs/submaps_${name}_$run.log" >&2; return 1; }
      manifests+=("$S/submaps/$name/$run/submaps.csv")
    done
    local val=()
    [ -s "$B/regions/${name}_val.txt" ] && val=(--val-regions "$B/regions/${name}_val.txt")
    "$(tool pcl_hfl_dataset)" split "${manifests[@]}" --test-regions "$B/regions/${name}_test.txt" "${val[@]}" \
      --output-dir "$S/splits/$name" >"$S/logs/split_$name.log" 2>&1 ||
      { echo "train_default_model.sh: splitting $name failed, see $S/logs/split_$name.log" >&2; return 1; }
    parts+=("$S/splits/$name/train.csv")
    # Ground to aerial in the same format: aerial discs of the whole world (the CS-Wild-Places database) against the
    # test-region scans. Not trained on.
    "$(tool pcl_hfl_dataset)" submaps aerial --tiles "$DATA/worlds/$name/aerial/tiles.csv" --spacing 15 \
      --run "${name}_aerial" --keep-ground --voxel 0.4 --radius 30 --min-points 1000 --threads "$THREADS" --resume \
      --output "$S/aerial/$name" >"$S/logs/aerial_$name.log" 2>&1 &&
      "$(tool pcl_hfl_dataset)" split "${manifests[@]}" "$S/aerial/$name/submaps.csv" --database-runs "${name}_aerial" \
        --database-whole-runs --test-regions "$B/regions/${name}_test.txt" --output-dir "$S/splits/${name}_g2a" \
        >>"$S/logs/aerial_$name.log" 2>&1 ||
      { echo "train_default_model.sh: the aerial discs of $name failed, see $S/logs/aerial_$name.log" >&2; return 1; }
  done
  # One manifest; world k (in --worlds order) shifted by k * 10 km in x so that worlds never neighbour.
  awk -F, -v OFS=, 'FNR == 1 { k = files++; for (i = 1; i <= NF; i++) col[$i] = i; if (k == 0) print; next }
    { $col["x"] = sprintf("%.3f", $col["x"] + 10000 * k); print }' "${parts[@]}" >"$S/train.csv.tmp" &&
    mv "$S/train.csv.tmp" "$S/train.csv" || return 1
  echo "train_default_model.sh: $S/train.csv: $(grep -c ',train,' "$S/train.csv") train, $(grep -c ',val,' "$S/train.csv") val" >&2
}

do_train() {
  mkdir -p "$RUN"
  local resume=()
  [ -f "$RUN/latest.ckpt" ] && resume=(--resume "$RUN/latest.ckpt")
  echo "train_default_model.sh: training into $RUN ${resume[*]} (log $RUN/train.log)" >&2
  "$(tool pcl_hfl_train)" --model-config "$TRAIN_CONFIG" --manifest "${MANIFEST:-$S/train.csv}" --output-dir "$RUN" \
    --epochs "$EPOCHS" "${TRAIN_OPTS[@]}" --threads "$THREADS" --quiet "${resume[@]}" >>"$RUN/train.log" 2>&1
}

# last_checkpoints DIR: DIR's last four e<N>.ckpt by epoch (stage 1's averaging window, and the export's).
last_checkpoints() { ls "$1"/e*.ckpt 2>/dev/null | sort -V | tail -n 4; }

# The fine-tuning: the bounding-box model of do_train moved to the shipped preprocessing (models/README.md).
FT_OPTS=(--crop-radius 30 --normalize-centre sensor --octree-depth 8 --batch-size 32 --batch-split-size 16 --lr 1e-4
         --warmup-epochs 0 --milestones 60 --pos-dist 10 --neg-dist 40 --eval-dist 10 --val-skip-same-run
         --val-rotate-queries --val-every 5 --save-every 5 --seed 46)

do_finetune() {
  local F="$RUN/finetune" start=$WEIGHTS ckpts resume=()
  mkdir -p "$F" || return 1
  if [ -z "$start" ]; then
    start="$F/start.pth"
    if [ ! -f "$start" ]; then
      mapfile -t ckpts < <(last_checkpoints "$RUN")
      [ ${#ckpts[@]} -gt 0 ] || { echo "train_default_model.sh: $RUN has no e<N>.ckpt to fine-tune (run train, or give --weights)" >&2; return 1; }
      "$HERE/share/scripts/export_weights.sh" ${BIN:+--bin "$BIN"} "$TRAIN_CONFIG" "$start" "${ckpts[@]}" || return 1
    fi
  fi
  [ -f "$F/latest.ckpt" ] && resume=(--resume "$F/latest.ckpt")
  echo "train_default_model.sh: fine-tuning $start into $F ${resume[*]} (log $F/train.log)" >&2
  "$(tool pcl_hfl_train)" --model-config "$TRAIN_CONFIG" --weights "$start" --manifest "${MANIFEST:-$S/train.csv}" \
    --output-dir "$F" --epochs "$FT_EPOCHS" "${FT_OPTS[@]}" --threads "$THREADS" --quiet "${resume[@]}" >>"$F/train.log" 2>&1
}

do_export() {
  local ckpts ckpt from="$RUN"
  ls "$RUN"/finetune/e*.ckpt >/dev/null 2>&1 && from="$RUN/finetune"
  if [ -n "$CHECKPOINT" ]; then
    IFS=, read -r -a ckpts <<<"$CHECKPOINT"
  else
    mapfile -t ckpts < <(last_checkpoints "$from")
    [ ${#ckpts[@]} -gt 0 ] || { echo "train_default_model.sh: $from has no e<N>.ckpt to export" >&2; return 1; }
  fi
  mkdir -p "$MODELS"
  # The trained network's weights alone (the mean of several checkpoints if given), in the official .pth layout (a
  # state dict), read back by every tool.
  "$HERE/share/scripts/export_weights.sh" ${BIN:+--bin "$BIN"} "$CONFIG" "$MODELS/default.pth" "${ckpts[@]}" || return 1
  ckpt=$(for c in "${ckpts[@]}"; do echo "${c#"$RUN"/}"; done | paste -sd' ')
  # The shipped config (the trained structure, its inference settings), naming its weights ([INFERENCE] weights=,
  # relative to the config). Loading the weights with it above checked that the structures agree.
  {
    echo "# The pcl_hfl default model: HOTFormerLoc trained on the simulated benchmark (models/README.md)."
    echo "# Made by share/scripts/train_default_model.sh export from $ckpt${ckpts[1]:+ (their mean)}."
    grep -v '^#' "$CONFIG"
    echo "weights=default.pth"   # the config's last section is [INFERENCE] (checked below)
  } >"$MODELS/default.cfg.tmp" || return 1
  [ "$(grep '^\[' "$MODELS/default.cfg.tmp" | tail -1)" = "[INFERENCE]" ] ||
    { echo "train_default_model.sh: $CONFIG must end with its [INFERENCE] section" >&2; return 1; }
  mv "$MODELS/default.cfg.tmp" "$MODELS/default.cfg"
  echo "train_default_model.sh: wrote $MODELS/default.pth ($(du -h "$MODELS/default.pth" | cut -f1)) and default.cfg" >&2
}

do_evaluate() {
  local E="$RUN/eval" model=(--model-config "$MODELS/default.cfg") w
  [ -n "$EVAL_MODEL" ] && read -r -a model <<<"$EVAL_MODEL"
  mkdir -p "$E"
  local eval_list=("${world_list[@]}")
  [ -n "$EVAL_WORLDS" ] && IFS=, read -r -a eval_list <<<"$EVAL_WORLDS"
  for w in "${eval_list[@]}"; do
    score_benchmark_world "$B" "${w%%:*}_${w#*:}" "$E" "$THREADS" "${model[@]}"
    case $? in 0 | 2) ;; *) return 1 ;; esac  # 2: a world without test clouds is skipped
  done
  # The single-scan test sets (scans step). pcl_hfl_eval scores every database run against every query run.
  mkdir -p "$E/scans"
  for w in "${eval_list[@]}"; do
    local name="${w%%:*}_${w#*:}" set db q threshold
    for set in g2g g2a; do
      if [ $set = g2g ]; then db="$S/splits/$name/database.csv" q=$db threshold=10
      else db="$S/splits/${name}_g2a/database.csv" q="$S/splits/${name}_g2a/queries.csv" threshold=15; fi
      [ -f "$db" ] || { echo "train_default_model.sh: $name has no single-scan $set test set (run scans)" >&2; continue; }
      local o="$E/scans/${name}_$set"
      cat "$db" <(tail -n +2 "$q") | awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; print "name,x,y,z,run"; next }
        { print $c["file"] "," $c["x"] "," $c["y"] "," $c["z"] "," $c["run"] }' | awk '!seen[$0]++' >"$o.meta.csv"
      tail -n +2 "$db" | cut -d, -f1 >"$o.db.list"
      [ $set = g2a ] && tail -n +2 "$q" | awk -F, '$5 !~ /_aerial$/' | cut -d, -f1 >"$o.q.list"
      local qdesc="$o.db.desc"  # ground to ground: the test scans query themselves (other runs only)
      "$(tool pcl_hfl_describe)" "${model[@]}" --threads "$THREADS" --list "$o.db.list" --combine --resume -q "$o.db.desc" ||
        return 1
      if [ $set = g2a ]; then
        qdesc="$o.q.desc"
        "$(tool pcl_hfl_describe)" "${model[@]}" --threads "$THREADS" --list "$o.q.list" --combine --resume -q "$qdesc" ||
          return 1
      fi
      "$(tool pcl_hfl_eval)" --database "$o.db.desc" --queries "$qdesc" --metadata "$o.meta.csv" \
          --threshold "$threshold" --csv "$o.csv" | tee "$o.txt" || return 1
    done
  done
  if [ -d "$HERE/../shared/data/hku_livox_loop1" ]; then
    local bin_opt=()
    [ -n "$BIN" ] && bin_opt=(--bin "$BIN")
    "$HERE/share/scripts/eval_real_sequences.sh" "${bin_opt[@]}" --out "$E/real" -- "${model[@]}" --threads "$THREADS" |
      tee "$E/real.txt" || return 1
  fi
}

for c in "${COMMANDS[@]}"; do
  echo "train_default_model.sh: == $c" >&2
  "do_$c" || { echo "train_default_model.sh: $c failed" >&2; exit 1; }
done
