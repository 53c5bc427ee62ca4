# SPDX-License-Identifier: BSD-3-Clause
"""Describing many submaps on a Dask cluster (dask.distributed), writing exactly the files pcl_hfl_describe writes.

Each task runs pcl_hfl_describe's own job (pcl_hfl.describe_files) on a chunk of the inputs in a worker process, so
the outputs, the resume rule (an output holding a valid descriptor of the same model is kept) and the per-input
error lines are the tool's. Nothing is sent back but summaries: the workers read the PCDs and write the .desc files
themselves, so every worker must see the input and output paths (a shared file system on a real cluster).

    from dask.distributed import Client
    import pcl_hfl.cluster
    client = Client("tcp://scheduler:8786")                  # or Client(LocalCluster(n_workers=2, ...))
    summary = pcl_hfl.cluster.describe_tree(client, "submaps/", "descriptors/", model={"preset": "default"})

From a shell: ``python3 -m pcl_hfl.cluster --local-workers 2 submaps/ descriptors/`` (--help). Scaling: docs/python.md.
``shard="I/N"`` (``--shard I/N``) describes the I-th of N parts of the tree, cut as batch_index.sh --shard cuts it.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from . import _pcl_hfl


def _describe_chunk(inputs: List[str], output: str, model: Dict[str, Any], resume: bool, fmt: str,
                    batch_size: int, threads: Optional[int]) -> Dict[str, Any]:
    """One task, in a worker: the tool's job on a chunk (the worker process keeps its thread count)."""
    if threads is not None:
        _pcl_hfl.set_num_threads(threads)
    return _pcl_hfl.describe_files(inputs, output, model=model, resume=resume, format=fmt, batch_size=batch_size)


def _chunks(items: Sequence[str], size: int) -> Iterable[List[str]]:
    for first in range(0, len(items), size):
        yield list(items[first:first + size])


def describe_on_cluster(client, jobs: Sequence[Tuple[Sequence[str], str]], *, model: Optional[Mapping[str, Any]] = None,
                        resume: bool = True, format: str = "desc", batch_size: int = 1, chunk_size: int = 32,
                        threads: Optional[int] = None) -> Dict[str, Any]:
    """Runs pcl_hfl_describe's job for each (inputs, output directory) of ``jobs`` on the cluster of ``client``.

    Each job's inputs are described into its output directory (which is created) exactly as
    ``pcl_hfl_describe [model options] [--resume] INPUTS... OUTPUT`` would: one <name>.desc per input, its
    descriptor named by the input path as given. The inputs are cut into tasks of ``chunk_size`` (a multiple of
    ``batch_size``, so that octree batches are the tool's). model: the keywords of pcl_hfl.Model (Model.options);
    resume: keep finished outputs (the default: a re-run after a crash does only what is left); threads: the
    library's threads in each worker (None: the worker's default, all its cores; give cores / workers-per-machine).

    Returns the summed {"done", "skipped", "failed", "messages", "tasks"}. Layout errors (two inputs writing one
    file) raise InvalidInputError before anything is sent.
    """
    if chunk_size < 1 or batch_size < 1 or chunk_size % batch_size:
        raise _pcl_hfl.InvalidInputError("chunk_size must be a positive multiple of batch_size")
    model = dict(model or {})
    model.pop("threads", None)
    tasks = []
    for inputs, output in jobs:
        inputs = [os.fspath(p) for p in inputs]
        output = os.fspath(output)
        if not inputs:
            continue
        os.makedirs(output, exist_ok=True)
        _pcl_hfl.describe_targets(inputs, output, format=format)  # refuses a layout the tool refuses
        for chunk in _chunks(inputs, chunk_size):
            tasks.append(client.submit(_describe_chunk, chunk, output, model, resume, format, batch_size, threads,
                                       pure=False))
    summary: Dict[str, Any] = {"done": 0, "skipped": 0, "failed": 0, "messages": [], "tasks": len(tasks)}
    for result in client.gather(tasks):
        for key in ("done", "skipped", "failed"):
            summary[key] += result[key]
        summary["messages"].extend(result["messages"])
    return summary


def parse_shard(shard) -> Tuple[int, int]:
    """``"I/N"`` or ``(I, N)`` with 1 <= I <= N, as batch_index.sh --shard takes it; else InvalidInputError."""
    if isinstance(shard, str):
        parsed = re.fullmatch(r"([1-9][0-9]*)/([1-9][0-9]*)", shard, re.ASCII)
        if not parsed:
            raise _pcl_hfl.InvalidInputError(f"shard must be I/N (e.g. 2/8), not '{shard}'")
        index, count = int(parsed.group(1)), int(parsed.group(2))
    else:
        try:
            index, count = (int(v) for v in shard)
        except (TypeError, ValueError):
            raise _pcl_hfl.InvalidInputError(f"shard must be I/N or (I, N), not {shard!r}") from None
    if not 1 <= index <= count:
        raise _pcl_hfl.InvalidInputError(f"shard {index}/{count}: I must be between 1 and N")
    return index, count


def shard_range(total: int, shard) -> Tuple[int, int]:
    """The rows [first, last) of shard I of N in a list of ``total``: (I-1)*total/N .. I*total/N, rounded down, so the
    N shards in order are the whole list (batch_index.sh's cut)."""
    index, count = parse_shard(shard)
    return (index - 1) * total // count, index * total // count


def tree_files(root: str, pattern: str = ".pcd") -> List[str]:
    """The ``*.pcd`` files under ``root`` (symbolic links followed), relative to it, in batch_index.sh's order:
    grouped by folder, folders and then paths compared byte by byte (``LC_ALL=C sort``), top-level files in the
    folder ``.``. This order is what --shard cuts, so every machine and both fan-outs pick the same files."""
    root = os.fspath(root)
    found = []
    for folder, dirs, files in os.walk(root, followlinks=True):
        rel = os.path.relpath(folder, root)
        parts = [] if rel == "." else rel.split(os.sep)
        up = {os.path.realpath(os.path.join(root, *parts[:i])) for i in range(len(parts))}
        if os.path.realpath(folder) in up:  # a link back up the tree: find -L reports the loop and skips it
            dirs[:] = []
            continue
        for f in files:
            if f.endswith(pattern) and os.path.isfile(os.path.join(folder, f)):
                found.append(os.path.normpath(os.path.join(rel, f)))

    def key(path: str):
        folder = os.path.dirname(path) or "."
        return os.fsencode(folder), os.fsencode(path)

    return sorted(found, key=key)


def shard_files(files: Sequence[str], shard) -> List[str]:
    """Shard I of N (``"I/N"`` or ``(I, N)``) of a tree_files list: its rows shard_range; an empty shard (more
    shards than files) raises InvalidInputError, as batch_index.sh refuses it."""
    first, last = shard_range(len(files), shard)
    if first == last:
        index, count = parse_shard(shard)
        raise _pcl_hfl.InvalidInputError(
            f"shard {index}/{count} of {len(files)} clouds is empty (more shards than clouds)")
    return list(files[first:last])


def folder_jobs(root: str, output: str, files: Sequence[str]) -> List[Tuple[List[str], str]]:
    """Jobs of tree_files paths: each run of files of one folder gives (their paths under ``root``, the same folder
    under ``output``), so that runs with equal file names do not collide."""
    jobs: List[Tuple[List[str], str]] = []
    for rel in files:
        out_dir = os.path.normpath(os.path.join(output, os.path.dirname(rel)))
        if not jobs or jobs[-1][1] != out_dir:
            jobs.append(([], out_dir))
        jobs[-1][0].append(os.path.join(root, rel))
    return jobs


def tree_jobs(root: str, output: str, pattern: str = ".pcd", shard=None) -> List[Tuple[List[str], str]]:
    """The jobs of every ``*.pcd`` under ``root`` (folder_jobs of tree_files), or of shard ``"I/N"`` of them."""
    root, output = os.fspath(root), os.fspath(output)
    files = tree_files(root, pattern)
    return folder_jobs(root, output, files if shard is None else shard_files(files, shard))


def describe_tree(client, root: str, output: str, shard=None, **options) -> Dict[str, Any]:
    """describe_on_cluster over every folder of PCDs under ``root``, mirrored under ``output``:
    ``root/a/b/x.pcd`` -> ``output/a/b/x.desc`` (named ``root/a/b/x.pcd``, as pcl_hfl_describe names it given that
    path). shard: ``"I/N"``, only that part of the tree (tree_jobs); the N shards together write the files of one
    run without. Options: those of describe_on_cluster."""
    return describe_on_cluster(client, tree_jobs(root, output, shard=shard), **options)


def _shard_argument(text: str) -> Tuple[int, int]:
    try:
        return parse_shard(text)
    except _pcl_hfl.InvalidInputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m pcl_hfl.cluster",
        description="Describe every PCD under ROOT on a Dask cluster into the same tree under OUT (the files "
                    "pcl_hfl_describe writes; finished ones are kept unless --no-resume).")
    parser.add_argument("root")
    parser.add_argument("out")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running scheduler (tcp://host:8786)")
    where.add_argument("--local-workers", type=int, default=2, help="else: a LocalCluster of this many processes")
    parser.add_argument("--threads", type=int, default=None, help="library threads per worker")
    parser.add_argument("--chunk-size", type=int, default=32)
    parser.add_argument("--shard", type=_shard_argument, metavar="I/N",
                        help="describe only the I-th of N parts of the tree (1 <= I <= N): the sorted file list cut "
                             "into N contiguous runs, batch_index.sh --shard's cut")
    parser.add_argument("--no-resume", action="store_true")
    parser.add_argument("--preset", default="default")
    parser.add_argument("--config")
    parser.add_argument("--weights")
    parser.add_argument("--precision", default="fp32")
    args = parser.parse_args(argv)
    files = tree_files(args.root)
    if args.shard is not None:  # before a cluster is started: an empty shard is an error
        try:
            selected = shard_files(files, args.shard)
        except _pcl_hfl.Error as e:
            print(f"pcl_hfl.cluster: error: {e}", file=sys.stderr)
            return 1
        first, last = shard_range(len(files), args.shard)
        print(f"pcl_hfl.cluster: shard {args.shard[0]}/{args.shard[1]}: clouds {first + 1}-{last} of {len(files)}",
              file=sys.stderr)
        files = selected
    jobs = folder_jobs(args.root, args.out, files)
    from dask.distributed import Client, LocalCluster

    model = {"preset": args.preset, "precision": args.precision}
    if args.config:
        model = {"config": args.config, "precision": args.precision}
    if args.weights:
        model["weights"] = args.weights
    cluster = None
    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.local_workers, threads_per_worker=1, processes=True)
        client = Client(cluster)
    try:
        s = describe_on_cluster(client, jobs, model=model, resume=not args.no_resume, chunk_size=args.chunk_size,
                                threads=args.threads)
    except _pcl_hfl.Error as e:
        print(f"pcl_hfl.cluster: error: {e}", file=sys.stderr)
        return 1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    for line in s["messages"]:
        print("pcl_hfl.cluster: " + line, file=sys.stderr)
    print(f"pcl_hfl.cluster: {s['done']} done, {s['skipped']} skipped, {s['failed']} failed", file=sys.stderr)
    if s["failed"] == 0:
        return 0
    return 3 if s["done"] + s["skipped"] > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
