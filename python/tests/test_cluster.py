# SPDX-License-Identifier: BSD-3-Clause
"""The Dask fan-out on a LocalCluster of 2 worker processes: byte for byte pcl_hfl_describe's files, resumable,
sharded as batch_index.sh shards."""
import os
import subprocess
import sys

import numpy as np
import pytest

import pcl_hfl
from conftest import ROOT, bits, run_tool, tool

distributed = pytest.importorskip("distributed", reason="python3-distributed is not installed")
import pcl_hfl.cluster  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def make_tree(root, scans):
    """Two runs with the same file names: root/run_a/*.pcd, root/run_b/*.pcd (links to HKU keyframes)."""
    for run, chosen in (("run_a", scans[0:7]), ("run_b", scans[150:157])):
        os.makedirs(root / run)
        for i, p in enumerate(chosen):
            os.symlink(p, root / run / f"{i:06d}.pcd")


def test_dask_fan_out_writes_the_tools_files_and_resumes(client, hku_scans, tmp_path):
    root, out, cli = tmp_path / "submaps", tmp_path / "out", tmp_path / "cli"
    make_tree(root, hku_scans)
    jobs = pcl_hfl.cluster.tree_jobs(str(root), str(out))
    assert [os.path.relpath(o, out) for _, o in jobs] == ["run_a", "run_b"]
    s = pcl_hfl.cluster.describe_tree(client, str(root), str(out), chunk_size=3, threads=1)
    assert (s["done"], s["skipped"], s["failed"], s["tasks"]) == (14, 0, 0, 6)
    workers = client.run(os.getpid)
    assert len(workers) == 2
    for inputs, output in jobs:
        rel = os.path.relpath(output, out)
        os.makedirs(cli / rel)
        # One library thread per worker here, so the tool's run is --threads 1: descriptors are bit-identical at the
        # same thread count (README, Threads).
        run_tool("pcl_hfl_describe", "-q", "--threads", 1, *inputs, cli / rel)
        for p in inputs:
            name = os.path.basename(p).replace(".pcd", ".desc")
            assert (out / rel / name).read_bytes() == (cli / rel / name).read_bytes(), f"{rel}/{name}"
    # Resumed: finished files are kept as they are, a missing one and a damaged one are done again.
    kept = out / "run_a" / "000001.desc"
    mtime = kept.stat().st_mtime_ns
    os.remove(out / "run_b" / "000003.desc")
    (out / "run_a" / "000005.desc").write_bytes(b"damaged")
    again = pcl_hfl.cluster.describe_tree(client, str(root), str(out), chunk_size=3, threads=1)
    assert (again["done"], again["skipped"], again["failed"]) == (2, 12, 0)
    assert kept.stat().st_mtime_ns == mtime
    for rel, name in (("run_b", "000003.desc"), ("run_a", "000005.desc")):
        assert (out / rel / name).read_bytes() == (cli / rel / name).read_bytes()


def test_dask_fan_out_refuses_what_the_tool_refuses(client, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "x.pcd").write_text("")
    with pytest.raises(pcl_hfl.InvalidInputError, match="would both write"):
        pcl_hfl.cluster.describe_on_cluster(client, [([tmp_path / "a" / "x.pcd", tmp_path / "b" / "x.pcd"],
                                                      tmp_path / "out")])
    with pytest.raises(pcl_hfl.InvalidInputError, match="multiple of batch_size"):
        pcl_hfl.cluster.describe_on_cluster(client, [], chunk_size=3, batch_size=2)


def make_unordered_tree(root, scans):
    """Folders whose byte order (batch_index.sh's sort) differs from a walk's: '.', 'B', 'a', 'a-b', 'a/b', then a
    linked folder; 9 clouds (links to HKU keyframes)."""
    layout = ["top.pcd", "a/x.pcd", "a/y.pcd", "a/b/z.pcd", "a-b/w.pcd", "B/v.pcd", "B/u.pcd"]
    for rel, scan in zip(layout, scans[10:]):
        os.makedirs((root / rel).parent, exist_ok=True)
        os.symlink(scan, root / rel)
    elsewhere = root.parent / "elsewhere"
    elsewhere.mkdir()
    for name, scan in (("l1.pcd", scans[40]), ("l2.pcd", scans[41])):
        os.symlink(scan, elsewhere / name)
    os.symlink(elsewhere, root / "linked")
    os.symlink(root, root / "a" / "loop")  # a link back up the tree is not followed (find -L skips it)


def desc_files(out):
    return sorted(os.path.relpath(os.path.join(d, f), out) for d, _, fs in os.walk(out) for f in fs
                  if f.endswith(".desc"))


def test_shards_pick_batch_index_files_and_together_make_one_run(client, hku_scans, tmp_path):
    root = tmp_path / "submaps"
    make_unordered_tree(root, hku_scans)
    order = ["top.pcd", "B/u.pcd", "B/v.pcd", "a/x.pcd", "a/y.pcd", "a-b/w.pcd", "a/b/z.pcd", "linked/l1.pcd",
             "linked/l2.pcd"]
    assert pcl_hfl.cluster.tree_files(root) == order
    whole = pcl_hfl.cluster.describe_tree(client, str(root), str(tmp_path / "whole"), chunk_size=2, threads=1)
    assert (whole["done"], whole["failed"]) == (9, 0)
    # Shard 2 through the command line (on the same scheduler), 1 and 3 through describe_tree.
    rc = pcl_hfl.cluster.main(["--scheduler", client.scheduler.address, "--threads", "1", "--chunk-size", "2",
                               "--shard", "2/3", str(root), str(tmp_path / "shard-2")])
    assert rc == 0
    for shard in ("1/3", (3, 3)):
        s = pcl_hfl.cluster.describe_tree(client, str(root), str(tmp_path / f"shard-{shard[0]}"), shard=shard,
                                          chunk_size=2, threads=1)
        assert (s["done"], s["failed"]) == (3, 0)
    shards = [desc_files(tmp_path / f"shard-{i}") for i in (1, 2, 3)]
    assert [f.replace(".desc", ".pcd") for s in shards for f in s] == sorted(order[0:3]) + sorted(order[3:6]) + \
        sorted(order[6:9])  # contiguous runs of the sorted list, disjoint
    union = sorted(f for s in shards for f in s)
    assert union == desc_files(tmp_path / "whole")
    for i, files in enumerate(shards, start=1):
        for f in files:
            assert (tmp_path / f"shard-{i}" / f).read_bytes() == (tmp_path / "whole" / f).read_bytes(), f
    # batch_index.sh --shard picks the same files (and describes them to the same rows).
    bin_dir = os.path.dirname(os.path.abspath(tool("pcl_hfl_describe")))  # the workers run in the tree
    for i in (1, 2, 3):
        r = subprocess.run([os.path.join(ROOT, "share", "scripts", "batch_index.sh"), "--bin", bin_dir, "-P", "1",
                            "--shard", f"{i}/3", str(root), str(tmp_path / f"batch-{i}"), "--", "--preset",
                            "default"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert desc_files(tmp_path / f"batch-{i}" / "desc") == shards[i - 1]
        for f in shards[i - 1]:
            ours = pcl_hfl.read_descriptors(tmp_path / f"shard-{i}" / f)
            theirs = pcl_hfl.read_descriptors(tmp_path / f"batch-{i}" / "desc" / f)
            assert theirs.names == [f.replace(".desc", ".pcd")] and ours.names == [str(root / theirs.names[0])]
            np.testing.assert_array_equal(bits(ours.data), bits(theirs.data))


def test_bad_or_empty_shards_are_refused(tmp_path):
    root = tmp_path / "submaps"
    root.mkdir()
    for name in ("a.pcd", "b.pcd"):
        (root / name).write_text("")
    for bad in ("0/3", "4/3", "2", "a/b", "1/0", "-1/2", "1/3/4", "٣/4"):
        r = subprocess.run([sys.executable, "-m", "pcl_hfl.cluster", "--shard", bad, str(root), str(tmp_path / "o")],
                           capture_output=True, text=True)
        assert r.returncode == 2, (bad, r.stderr)
        assert "--shard" in r.stderr, r.stderr
        with pytest.raises(pcl_hfl.InvalidInputError):
            pcl_hfl.cluster.tree_jobs(root, tmp_path / "o", shard=bad)
    for bad in ((0, 1), (2, 1), (1,), None.__class__):
        with pytest.raises(pcl_hfl.InvalidInputError):
            pcl_hfl.cluster.parse_shard(bad)
    # Two clouds in three shards: the first is empty, refused as batch_index.sh refuses it (exit 1, no cluster).
    with pytest.raises(pcl_hfl.InvalidInputError, match="empty"):
        pcl_hfl.cluster.tree_jobs(root, tmp_path / "o", shard="1/3")
    assert pcl_hfl.cluster.main(["--shard", "1/3", str(root), str(tmp_path / "o")]) == 1
    assert [len(i) for i, _ in pcl_hfl.cluster.tree_jobs(root, tmp_path / "o", shard="2/3")] == [1]
    assert not (tmp_path / "o").exists()
