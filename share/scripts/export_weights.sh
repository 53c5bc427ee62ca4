#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# export_weights.sh: one trained network's weights in the official .pth layout (a state dict) from one checkpoint,
# or the element-wise mean of several checkpoints of one run (pcl_hfl_train --average). Written atomically: OUT.pth
# appears complete or not at all. The training scripts' export step.
#   export_weights.sh [--bin DIR] CONFIG OUT.pth CHECKPOINT...
set -euo pipefail
BIN=${PCL_HFL_BIN:-}
if [ "${1:-}" = --bin ]; then BIN=$2; shift 2; fi
if [ $# -lt 3 ]; then
  sed -n '3,6p' "$0" >&2
  exit 2
fi
config=$1 out=$2
shift 2
tool() { if [ -n "$BIN" ]; then echo "$BIN/$1"; else command -v "$1" || echo "$1"; fi; }
if [ $# -gt 1 ]; then
  "$(tool pcl_hfl_train)" --model-config "$config" --average "$@" --output-weights "$out.tmp"
else
  "$(tool pcl_hfl_bench)" --model-config "$config" --weights "$1" --save-weights "$out.tmp"
fi
mv "$out.tmp" "$out"
