#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# batch_index.sh: describe a directory tree of .pcd submaps in parallel, then build one descriptor index.
# Resumable: after a kill (or a crash, or new files in the tree) run the same command again; valid outputs are kept.
set -u -o pipefail

usage() {
  cat <<'EOF'
Usage: batch_index.sh [options] TREE OUT -- MODEL_OPTIONS...

Describes every *.pcd below TREE with pcl_hfl_describe (one process per chunk of files of one directory,
--threads 1 each unless MODEL_OPTIONS give --threads, -P of them at once), writing OUT/desc/<same relative path>.desc, then builds OUT/map.hfli with
pcl_hfl_index. Descriptor names are the paths relative to TREE (e.g. run1/000123.pcd): use those names in the
positions CSV. MODEL_OPTIONS go to pcl_hfl_describe (e.g. --preset cs-wild-places --weights w.pth).

Options:
  -P, --jobs N        parallel describe processes (default: nproc)
  --chunk N           clouds per describe process (default 64; the model is loaded once per process)
  --positions CSV     name,x,y[,z] positions attached to the index (pcl_hfl_index --positions)
  --mode M            index search mode: exact | kdtree | kmeans | int8 | faiss (default exact)
  --faiss F           faiss structure (implies --mode faiss): ivfpq | hnsw | a FAISS factory string
  --shard I/N         describe and index only the I-th of N parts of the tree (1 <= I <= N): the sorted file
                      list cut into N contiguous runs, the same on every machine (and in the Python fan-out,
                      python3 -m pcl_hfl.cluster --shard I/N). Merging the N indexes in order
                      (pcl_hfl_index --merge -o map.hfli OUT1/map.hfli ... OUTN/map.hfli) gives the index of the
                      whole tree. Give each shard its own OUT; build shards in exact mode and choose the mode when
                      merging (docs/retrieval.md: GNU parallel over SSH hosts, Slurm job arrays)
  --bin DIR           where pcl_hfl_describe and pcl_hfl_index are (default: $PCL_HFL_BIN, else PATH)
  -h, --help          this help

Outputs: OUT/desc/... (descriptors), OUT/map.hfli (the index), OUT/describe.log (one line per failed cloud).
Exit status: 0 all described and indexed; 1 failure (nothing described, index not built, tools missing);
2 bad usage (also bad MODEL_OPTIONS); 3 some clouds failed (listed in OUT/describe.log), the rest are indexed.
Example:
  share/scripts/batch_index.sh -P 8 --positions poses.csv submaps map -- \
      --preset cs-wild-places --weights hotformerloc_cs-wild-places.pth
  build/pcl_hfl_query -i map/map.hfli --weights hotformerloc_cs-wild-places.pth scan.pcd
EOF
}

die() { echo "batch_index.sh: error: $1" >&2; exit "${2:-1}"; }
usage_error() { echo "batch_index.sh: $1 (see batch_index.sh --help)" >&2; exit 2; }

# ---- worker mode (the script runs itself once per chunk; configuration comes through the environment) ----
if [ "${1:-}" = "--worker" ]; then
  chunk="$2"
  mapfile -d '' model_args < "$PCL_HFL_BATCH_JOBS/describe.args"
  first=$(head -n 1 "$chunk")
  rel_dir=$(dirname "$first")
  out_dir="$PCL_HFL_BATCH_OUT/desc/$rel_dir"
  mkdir -p "$out_dir" || exit 1
  target="$out_dir"  # pcl_hfl_describe writes <name>.desc per input into an existing directory
  # One thread per process (the parallelism is across processes), unless MODEL_OPTIONS say otherwise.
  threads=(--threads 1)
  for a in "${model_args[@]}"; do case "$a" in --threads|--threads=*) threads=() ;; esac; done
  cd "$PCL_HFL_BATCH_TREE" || exit 1
  "$PCL_HFL_BATCH_DESCRIBE" "${threads[@]}" --resume -q "${model_args[@]}" --list "$chunk" "$target" \
    2> "$chunk.log"
  rc=$?
  echo "$rc" > "$chunk.rc"
  exit 0  # statuses are collected from the .rc files, so one failing chunk does not stop the others
fi

jobs=$(nproc 2>/dev/null || echo 1)
chunk_size=64
positions=""
mode=""
faiss=""
shard=""
bin_dir="${PCL_HFL_BIN:-}"
positional=()
model_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    -P|--jobs) [ $# -ge 2 ] || usage_error "$1 needs a value"; jobs="$2"; shift 2 ;;
    --chunk) [ $# -ge 2 ] || usage_error "$1 needs a value"; chunk_size="$2"; shift 2 ;;
    --positions) [ $# -ge 2 ] || usage_error "$1 needs a value"; positions="$2"; shift 2 ;;
    --mode) [ $# -ge 2 ] || usage_error "$1 needs a value"; mode="$2"; shift 2 ;;
    --faiss) [ $# -ge 2 ] || usage_error "$1 needs a value"; faiss="$2"; shift 2 ;;
    --shard) [ $# -ge 2 ] || usage_error "$1 needs a value"; shard="$2"; shift 2 ;;
    --bin) [ $# -ge 2 ] || usage_error "$1 needs a value"; bin_dir="$2"; shift 2 ;;
    --) shift; model_args=("$@"); break ;;
    -*) usage_error "unknown option '$1'" ;;
    *) positional+=("$1"); shift ;;
  esac
done
[ ${#positional[@]} -eq 2 ] || usage_error "need TREE and OUT"
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || usage_error "-P must be a positive integer, not '$jobs'"
[[ "$chunk_size" =~ ^[1-9][0-9]*$ ]] || usage_error "--chunk must be a positive integer, not '$chunk_size'"
[ ${#model_args[@]} -gt 0 ] || usage_error "no MODEL_OPTIONS after -- (e.g. -- --preset cs-wild-places --weights w.pth)"
tree="${positional[0]}"
out="${positional[1]}"
case "$mode" in ""|exact|kdtree|kmeans|int8|faiss) ;; *) usage_error "--mode must be exact, kdtree, kmeans, int8 or faiss, not '$mode'" ;; esac
shard_index=1
shard_count=1
if [ -n "$shard" ]; then
  [[ "$shard" =~ ^([1-9][0-9]*)/([1-9][0-9]*)$ ]] || usage_error "--shard must be I/N (e.g. 2/8), not '$shard'"
  shard_index=${BASH_REMATCH[1]}
  shard_count=${BASH_REMATCH[2]}
  [ "$shard_index" -le "$shard_count" ] || usage_error "--shard $shard: I must be at most N"
fi
[ -d "$tree" ] || die "TREE '$tree' is not a directory"
[ -z "$positions" ] || [ -r "$positions" ] || die "cannot read positions file '$positions'"

tool() {
  if [ -n "$bin_dir" ]; then echo "$bin_dir/$1"; else command -v "$1" || echo "$1"; fi
}
describe=$(tool pcl_hfl_describe)
index=$(tool pcl_hfl_index)
[ -x "$describe" ] || die "pcl_hfl_describe not found (give --bin DIR or set PCL_HFL_BIN)"
[ -x "$index" ] || die "pcl_hfl_index not found (give --bin DIR or set PCL_HFL_BIN)"

mkdir -p "$out/desc" || die "cannot create '$out'"
tree=$(realpath "$tree") && out=$(realpath "$out") || die "cannot resolve TREE or OUT"
[ -z "$positions" ] || positions=$(realpath "$positions")

# One run per OUT at a time: the stale-temporary cleanup below would hurt a concurrent run.
exec 9> "$out/.lock" || die "cannot create '$out/.lock'"
flock -n 9 || die "another batch_index.sh is running on '$out'"
# Temporaries of a killed run are never valid outputs (they would be invisible to *.desc globs anyway).
find "$out" -name '*.tmp.*' -type f -delete

jobs_dir="$out/.jobs"
rm -rf "$jobs_dir" && mkdir -p "$jobs_dir" || die "cannot create '$jobs_dir'"
printf '%s\0' "${model_args[@]}" > "$jobs_dir/describe.args"

# The inputs, grouped by directory (so a chunk writes into one output directory), cut into chunks.
inputs="$jobs_dir/inputs.txt"
(cd "$tree" && find -L . -type f -name '*.pcd' -printf '%P\n') \
  | awk '{ d = $0; sub(/\/[^\/]*$/, "", d); if (d == $0) d = "."; print d "\t" $0 }' \
  | LC_ALL=C sort -t "$(printf '\t')" -k1,1 -k2,2 | cut -f2- > "$inputs.all"
all=$(wc -l < "$inputs.all")
[ "$all" -gt 0 ] || die "no .pcd files below '$tree'"
# Shard I of N: lines (I-1)*all/N + 1 .. I*all/N of the sorted list, so the shards in order are the whole list.
first=$(( (shard_index - 1) * all / shard_count + 1 ))
last=$(( shard_index * all / shard_count ))
awk -v a="$first" -v b="$last" 'NR >= a && NR <= b' "$inputs.all" > "$inputs"
total=$(wc -l < "$inputs")
[ "$total" -gt 0 ] || die "shard $shard of $all clouds is empty (more shards than clouds)"
[ -z "$shard" ] || echo "batch_index.sh: shard $shard: clouds $first-$last of $all" >&2
awk -v dir="$jobs_dir" -v n="$chunk_size" '
  { d = $0; sub(/\/[^\/]*$/, "", d); if (d == $0) d = ".";
    if (d != prev || count == n) { ++chunk; count = 0; prev = d; file = sprintf("%s/chunk-%06d.list", dir, chunk) }
    print $0 >> file; ++count; close(file) }' "$inputs"

echo "batch_index.sh: describing $total clouds with $jobs processes" >&2
export PCL_HFL_BATCH_JOBS="$jobs_dir" PCL_HFL_BATCH_OUT="$out" PCL_HFL_BATCH_TREE="$tree" \
       PCL_HFL_BATCH_DESCRIBE="$describe"
self=$(realpath "$0")
chunks=$(find "$jobs_dir" -name 'chunk-*.list' | wc -l)
# A progress line every PCL_HFL_PROGRESS_SECONDS (10 s) while the workers run, also into logs and pipes, and a last
# one when they are done (a short run prints at least that).
(
  while sleep "${PCL_HFL_PROGRESS_SECONDS:-10}"; do
    finished=$(find "$jobs_dir" -name 'chunk-*.list.rc' | wc -l)
    echo "batch_index.sh: progress $finished/$chunks chunks described" >&2
  done
) 9>&- &  # without the lock's descriptor: a lingering sleep must not hold the lock
progress_pid=$!
if command -v parallel > /dev/null 2>&1; then
  find "$jobs_dir" -name 'chunk-*.list' | sort | parallel --will-cite -j "$jobs" "$self" --worker {}
else
  find "$jobs_dir" -name 'chunk-*.list' -print0 | sort -z | xargs -0 -n 1 -P "$jobs" "$self" --worker
fi
kill "$progress_pid" 2> /dev/null
wait "$progress_pid" 2> /dev/null
echo "batch_index.sh: progress $(find "$jobs_dir" -name 'chunk-*.list.rc' | wc -l)/$chunks chunks described" >&2

# Collect: one line per failed cloud into describe.log; a usage error means bad MODEL_OPTIONS.
: > "$out/describe.log"
usage_failed=0
chunk_failed=0
for rc_file in "$jobs_dir"/chunk-*.list.rc; do
  [ -e "$rc_file" ] || continue
  log="${rc_file%.rc}.log"
  rc=$(cat "$rc_file")
  case "$rc" in
    0) ;;
    2) usage_failed=1; chunk_failed=1 ;;
    *) chunk_failed=1 ;;
  esac
  grep -e ': error: ' -e '(see ' "$log" >> "$out/describe.log"
done
if [ "$usage_failed" -eq 1 ]; then
  head -n 1 "$out/describe.log" >&2
  exit 2
fi

# Index the outputs of the inputs that exist now (stale outputs of removed clouds stay out).
desc_list="$jobs_dir/desc.list"
: > "$desc_list"
while IFS= read -r rel; do
  d="$out/desc/${rel%.pcd}.desc"
  [ -f "$d" ] && printf '%s\0' "$d" >> "$desc_list"
done < "$inputs"
described=$(tr -cd '\0' < "$desc_list" | wc -c)
failed=$((total - described))
[ "$described" -gt 0 ] || die "no cloud could be described (see $out/describe.log)"
[ "$failed" -eq 0 ] || [ "$chunk_failed" -eq 1 ] || die "$failed outputs are missing but no describe run failed"

# The index grows from slices of the list (100k paths do not fit in one argument list), in exact mode; every
# slice call also re-attaches the positions. A last call applies the mode, so a structure (FLANN trees, a FAISS
# index trained on a sample) is built once, over the whole map.
extra=()
[ -z "$positions" ] || extra+=(--positions "$positions")
mode_args=()
[ -z "$mode" ] || mode_args+=(--mode "$mode")
[ -z "$faiss" ] || mode_args+=(--faiss "$faiss")
partial="$out/.map.hfli.partial"
rm -f "$partial"
xargs -0 -n 1000 -s 1000000 sh -c '
  index="$1"; partial="$2"; shift 2
  if [ -f "$partial" ]; then exec "$index" --base "$partial" -o "$partial" "$@"; fi
  exec "$index" -o "$partial" "$@"
' _ "$index" "$partial" "${extra[@]}" < "$desc_list" 2> "$jobs_dir/index.log"
rc=$?
if [ "$rc" -eq 0 ] && [ ${#mode_args[@]} -gt 0 ]; then
  "$index" --base "$partial" -o "$partial" "${mode_args[@]}" 2>> "$jobs_dir/index.log"
  rc=$?
fi
if [ "$rc" -ne 0 ] || ! mv -f "$partial" "$out/map.hfli"; then
  grep -v ': descriptors$' "$jobs_dir/index.log" | tail -n 1 >&2
  rm -f "$partial"
  exit 1
fi
grep 'positions matched' "$jobs_dir/index.log" | tail -n 1 >&2
echo "batch_index.sh: $described of $total clouds indexed into $out/map.hfli, $failed failed" >&2
[ "$failed" -eq 0 ] || { echo "batch_index.sh: failures are listed in $out/describe.log" >&2; exit 3; }
exit 0
