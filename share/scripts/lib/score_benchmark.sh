# SPDX-License-Identifier: BSD-3-Clause
# Sourced by train_default_model.sh and train_crossview_model.sh (not run on its own): the simulated benchmark's
# scoring of one world by its official pickles. The caller defines tool() (the path of a pcl_hfl_* tool).

# score_benchmark_world BENCH NAME OUT THREADS MODEL...: describes the test clouds of world NAME (BENCH/meta/NAME.csv)
# with the model options MODEL into OUT/NAME.desc (resumable), then scores the ground-to-aerial split NAME and, where
# two ground runs reach its test regions, the ground-to-ground split NAME_g2g with pcl_hfl_eval and the pickles of
# BENCH/pickles: the table on stdout and in OUT/SPLIT.txt, the CSV in OUT/SPLIT.csv. Returns 2 when the world has no
# test clouds (nothing to score), 1 when a tool fails.
score_benchmark_world() {
  local bench=$1 name=$2 out=$3 threads=$4 split
  shift 4
  [ -f "$bench/meta/$name.csv" ] || { echo "$name has no test clouds in $bench (make the benchmark first)" >&2; return 2; }
  tail -n +2 "$bench/meta/$name.csv" | cut -d, -f1 >"$out/$name.list" || return 1
  "$(tool pcl_hfl_describe)" "$@" --threads "$threads" --list "$out/$name.list" --combine --resume -q "$out/$name.desc" ||
    return 1
  local splits=("$name")
  # Ground to ground needs two runs inside the test regions (a world whose other runs give no submap there has none).
  if [ "$(awk -F, 'NR > 1 { print $5 }' "$bench/splits/${name}_g2g/database.csv" 2>/dev/null | sort -u | grep -c .)" -ge 2 ]; then
    splits+=("${name}_g2g")
  else
    echo "$name: fewer than two ground runs in its test regions: no ground-to-ground" >&2
  fi
  for split in "${splits[@]}"; do
    echo "== $split"
    "$(tool pcl_hfl_eval)" --database "$out/$name.desc" \
      --official-database "$bench/pickles/${split}_evaluation_database.pickle" \
      --official-queries "$bench/pickles/${split}_evaluation_query.pickle" --dataset-root "$bench" \
      --csv "$out/$split.csv" | tee "$out/$split.txt" || return 1
  done
}
