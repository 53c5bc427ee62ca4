# SPDX-License-Identifier: BSD-3-Clause
"""The Dask fan-out on a LocalCluster of 2 worker processes: byte for byte pcl_hfl_describe's files, resumable."""
import os

import pytest

import pcl_hfl
from conftest import run_tool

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
