#!/usr/bin/env bash
# train_default_model.sh: from nothing to the shipped default model (models/default.pth + models/default.cfg):
# the simulated benchmark, training with pcl_hfl_train (resumable), the export of the weights in the official .pth
# layout, and the evaluation on the simulated test regions. Every step can be re-run: it continues where it stopped.
set -u -o pipefail

usage() {
  cat <<'EOF_USAGE'
Usage: train_default_model.sh [options] COMMAND...

Commands (in order; `all` runs them all):
  data      share/scripts/make_sim_benchmark.sh: the simulated worlds and the benchmark in DATA/benchmark
  train     pcl_hfl_train on DATA/benchmark/train.csv into RUN/ (continues from RUN/latest.ckpt when it exists)
  export    RUN/best.ckpt (or --checkpoint) -> OUT_MODELS/default.pth (official .pth layout) + default.cfg
  evaluate  describe every test cloud with the exported model; AR@1 / AR@1% / MRR per world, ground-to-aerial and
            ground-to-ground, into RUN/eval/; then the real sequences of ../shared/data when they are there
            (share/scripts/eval_real_sequences.sh: HKU loop and MulRan held-out stretch) into RUN/eval/real.txt
  all       data train export evaluate

Options:
  --data DIR          benchmark folder (default /work/simbench)
  --run DIR           training folder: checkpoints, training_log.csv, train.log (default /work/train-default)
  --models DIR        where export writes default.pth and default.cfg (default: models/ of this checkout)
  --config FILE       model config to train (default share/training/default.cfg)
  --manifest FILE     training manifest (default DATA/benchmark/train.csv)
  --val-every N       validate every N epochs (default 4)
  --val-aerial-every N  validate on every N-th aerial validation cloud only (default 3; 1: all. Each validation
                      describes every validation cloud, and the aerial ones lie on a 10 m grid)
  --worlds LIST       worlds of the benchmark (default forest:1,forest:2,forest:3,urban:1,urban:2)
  --scale S           tiny | standard (default standard)
  --simulate-args A   extra pcl_hfl_simulate options (default "--size 500 --route-length 800 --runs 4 --scanners
                      vlp16_spinning:handheld,vlp32c:backpack,livox_avia:handheld,vlp32c:vehicle": 500 m
                      worlds, four 800 m ground runs; the Livox run gives submaps only where it gathers 4096 points)
  --train-aerial-spacing M  aerial training clouds on an M m grid (default 20; evaluation keeps the 10 m grid)
  --epochs N          training epochs (default 12)
  --batch-size N      clouds per batch (default 32; sub-batches of 16)
  --warmup-epochs N   learning-rate warm-up epochs (default 0)
  --milestones LIST   epochs (after the warm-up) after which the learning rate falls x0.1 (default 9)
  --eval-worlds LIST  worlds the evaluate step describes (default: --worlds; each is ~2,800 clouds)
  --checkpoint FILE   checkpoint to export (default RUN/best.ckpt)
  --threads N         threads (default 2)
  --bin DIR           the pcl_hfl_* tools (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Training runs in the foreground; to keep it alive after logging out:
  nohup nice -n 19 share/scripts/train_default_model.sh train >/dev/null 2>&1 &
  (its log is RUN/train.log; kill it at any time and run the same command again to continue)
EOF_USAGE
}

HERE=$(cd "$(dirname "$0")/../.." && pwd)
DATA=/work/simbench
RUN=/work/train-default
MODELS="$HERE/models"
CONFIG="$HERE/share/training/default.cfg"
WORLDS=forest:1,forest:2,forest:3,urban:1,urban:2
SCALE=standard
SIM_ARGS="--size 500 --route-length 800 --runs 4 --scanners vlp16_spinning:handheld,vlp32c:backpack,livox_avia:handheld,vlp32c:vehicle"
AERIAL_SPACING=20
EPOCHS=12
MANIFEST=
VAL_EVERY=4
VAL_AERIAL_EVERY=3
WARMUP=0
BATCH=32
MILESTONES=9
CHECKPOINT=
EVAL_WORLDS=
THREADS=2
BIN=${PCL_HFL_BIN:-}
COMMANDS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --data) DATA=${2:?}; shift 2 ;;
    --run) RUN=${2:?}; shift 2 ;;
    --models) MODELS=${2:?}; shift 2 ;;
    --config) CONFIG=${2:?}; shift 2 ;;
    --worlds) WORLDS=${2:?}; shift 2 ;;
    --scale) SCALE=${2:?}; shift 2 ;;
    --simulate-args) SIM_ARGS=${2?}; shift 2 ;;
    --train-aerial-spacing) AERIAL_SPACING=${2:?}; shift 2 ;;
    --epochs) EPOCHS=${2:?}; shift 2 ;;
    --manifest) MANIFEST=${2:?}; shift 2 ;;
    --val-every) VAL_EVERY=${2:?}; shift 2 ;;
    --val-aerial-every) VAL_AERIAL_EVERY=${2:?}; shift 2 ;;
    --batch-size) BATCH=${2:?}; shift 2 ;;
    --warmup-epochs) WARMUP=${2:?}; shift 2 ;;
    --milestones) MILESTONES=${2:?}; shift 2 ;;
    --eval-worlds) EVAL_WORLDS=${2:?}; shift 2 ;;
    --checkpoint) CHECKPOINT=${2:?}; shift 2 ;;
    --threads) THREADS=${2:?}; shift 2 ;;
    --bin) BIN=${2:?}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    data|train|export|evaluate) COMMANDS+=("$1"); shift ;;
    all) COMMANDS+=(data train export evaluate); shift ;;
    *) echo "train_default_model.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ ${#COMMANDS[@]} -gt 0 ] || { usage >&2; exit 2; }
tool() { if [ -n "$BIN" ]; then echo "$BIN/$1"; else command -v "$1" || echo "$1"; fi; }
B="$DATA/benchmark"
IFS=, read -r -a world_list <<<"$WORLDS"

# The recipe (models/README.md says why): batches (default 32) in sub-batches of 16, lr 1e-3 after a warm-up
# (default none), x0.1 after the milestones (default epoch 9); validation (default every 4 epochs) on each world's
# validation disc, ground and aerial clouds alike, other runs only, true positive within 30 m (the CS-Wild-Places
# threshold), each query rotated by a fixed random yaw.
TRAIN_OPTS=(--batch-size "$BATCH" --batch-split-size 16 --lr 1e-3 --warmup-epochs "$WARMUP" --milestones "$MILESTONES"
            --pos-dist 15 --neg-dist 60 --eval-dist 30 --val-skip-same-run --val-rotate-queries --val-every "$VAL_EVERY"
            --save-every 10 --seed 42)

do_data() {
  local args=(--scale "$SCALE" --worlds "$WORLDS" --threads "$THREADS" --train-aerial-spacing "$AERIAL_SPACING")
  [ -n "$BIN" ] && args+=(--bin "$BIN")
  [ -n "$SIM_ARGS" ] && args+=(--simulate-args "$SIM_ARGS")
  "$HERE/share/scripts/make_sim_benchmark.sh" "${args[@]}" "$DATA"
}

do_train() {
  mkdir -p "$RUN"
  local resume=()
  [ -f "$RUN/latest.ckpt" ] && resume=(--resume "$RUN/latest.ckpt")
  local manifest=${MANIFEST:-$B/train.csv}
  if [ "$VAL_AERIAL_EVERY" -gt 1 ]; then
    awk -F, -v k="$VAL_AERIAL_EVERY" 'NR == 1 || !($6 == "val" && $5 ~ /_aerial$/) || (n++ % k == 0)' "$manifest" \
      >"$RUN/train_manifest.csv" || return 1
    manifest=$RUN/train_manifest.csv
  fi
  echo "train_default_model.sh: training into $RUN ${resume[*]} (log $RUN/train.log)" >&2
  "$(tool pcl_hfl_train)" --model-config "$CONFIG" --manifest "$manifest" --output-dir "$RUN" \
    --epochs "$EPOCHS" "${TRAIN_OPTS[@]}" --threads "$THREADS" --quiet "${resume[@]}" >>"$RUN/train.log" 2>&1
}

do_export() {
  local ckpt=${CHECKPOINT:-$RUN/best.ckpt}
  mkdir -p "$MODELS"
  # The trained network's weights alone, in the official .pth layout (a state dict), read back by every tool.
  "$(tool pcl_hfl_bench)" --model-config "$CONFIG" --weights "$ckpt" --save-weights "$MODELS/default.pth.tmp" &&
    mv "$MODELS/default.pth.tmp" "$MODELS/default.pth" || return 1
  # The config it was trained with, naming its weights ([INFERENCE] weights=, relative to the config).
  {
    echo "# The pcl_hfl default model: HOTFormerLoc trained on the simulated benchmark (models/README.md)."
    echo "# Made by share/scripts/train_default_model.sh export from $(basename "$ckpt")."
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
  mkdir -p "$E"
  local eval_list=("${world_list[@]}")
  [ -n "$EVAL_WORLDS" ] && IFS=, read -r -a eval_list <<<"$EVAL_WORLDS"
  for w in "${eval_list[@]}"; do
    local name="${w%%:*}_${w#*:}"
    [ -f "$B/meta/$name.csv" ] || { echo "train_default_model.sh: $name has no test queries" >&2; continue; }
    tail -n +2 "$B/meta/$name.csv" | cut -d, -f1 >"$E/$name.list"
    "$(tool pcl_hfl_describe)" "${model[@]}" --threads "$THREADS" --list "$E/$name.list" --combine --resume -q "$E/$name.desc" ||
      return 1
    for split in "$name" "${name}_g2g"; do
      "$(tool pcl_hfl_eval)" --database "$E/$name.desc" \
        --official-database "$B/pickles/${split}_evaluation_database.pickle" \
        --official-queries "$B/pickles/${split}_evaluation_query.pickle" --dataset-root "$B" \
        --csv "$E/$split.csv" | tee "$E/$split.txt" || return 1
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
