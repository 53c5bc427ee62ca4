#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Start-up figures of docs/benchmarks.md: wall time and peak RSS of whole processes, as a shell loop of one-shot
# calls sees them. Each command runs RUNS times; the median wall time and the largest peak RSS are printed.
#   scripts/bench_startup.sh BUILD_DIR WEIGHTS.pth CLOUD.pcd [RUNS] [SCAN.pcd]
# WEIGHTS: full-size weights in the official layout, e.g. from `BUILD_DIR/pcl_hfl_bench --save-weights W.pth`.
# SCAN: what the default model is described on (default: CLOUD). BUILD_DIR may be any folder holding the tools.
set -euo pipefail
if [ $# -lt 3 ]; then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
build=$1 weights=$2 cloud=$3 runs=${4:-5} scan=${5:-$3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

measure() {  # label, command...
  local label=$1
  shift
  local walls=() peak=0
  for _ in $(seq "$runs"); do
    /usr/bin/time -f "%e %M" -o "$out/time" "$@" >/dev/null 2>"$out/stderr" || { cat "$out/stderr" >&2; exit 1; }
    read -r wall kib <"$out/time"
    walls+=("$wall")
    [ "$kib" -gt "$peak" ] && peak=$kib
  done
  local median
  median=$(printf '%s\n' "${walls[@]}" | sort -g | awk '{v[NR]=$1} END {print (NR%2 ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2)}')
  printf '%-58s median %6.2f s   peak RSS %6.1f MB   (%s)\n' "$label" "$median" "$(echo "$peak" | awk '{print $1*1.024/1000}')" \
    "$(printf '%s ' "${walls[@]}")"
}

measure "pcl_hfl_describe -h" "$build/pcl_hfl_describe" -h
measure "pcl_hfl_describe SCAN (the default model)" "$build/pcl_hfl_describe" -q "$scan" "$out/scan.desc"
measure "pcl_hfl_describe --weights W (one cloud)" \
  "$build/pcl_hfl_describe" -q --preset cs-wild-places --weights "$weights" "$cloud" "$out/one.desc"
measure "pcl_hfl_describe --random-weights (one cloud)" \
  "$build/pcl_hfl_describe" -q --preset cs-wild-places --random-weights "$cloud" "$out/one.desc"
for tool in pcl_hfl_index pcl_hfl_query pcl_hfl_eval; do
  measure "$tool --help" "$build/$tool" --help
done
measure "pcl_hfl_index -o map.hfli one.desc" "$build/pcl_hfl_index" -o "$out/map.hfli" "$out/one.desc"
measure "pcl_hfl_query -i map.hfli one.desc" "$build/pcl_hfl_query" -i "$out/map.hfli" -k 1 "$out/one.desc"
