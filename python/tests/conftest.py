# SPDX-License-Identifier: BSD-3-Clause
"""What the pytest suite of the Python package shares: where ../shared and the C++ tools are, the default model, and
the descriptors pcl_hfl_describe writes for HKU keyframes (the reference every round trip is held to).

Run by ctest (python_package: PYTHONPATH=<build>/python, PCL_HFL_BIN=<build>) or by hand:
    PYTHONPATH=build/python PCL_HFL_BIN=build /usr/bin/python3 -m pytest python/tests
Tests that need ../shared skip with a message when it is absent (as the C++ suites do), and fail when it is there
but lacks what they read. Tests that run the tools skip without PCL_HFL_BIN (an installed package alone).
"""
import os
import subprocess

import numpy as np
import pytest

import pcl_hfl

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def shared_dir():
    d = os.environ.get("PCL_HFL_SHARED_DIR") or os.path.join(ROOT, "..", "shared")
    d = os.path.normpath(d)
    return d if os.path.isdir(os.path.join(d, "data")) or os.path.isdir(os.path.join(d, "fixtures")) else None


def require_shared(rel):
    """The path of ../shared/<rel>: skip without ../shared, fail when ../shared lacks it."""
    d = shared_dir()
    if d is None:
        pytest.skip(f"../shared is absent: skipping (needs the shared fixtures/data: ../shared/{rel})")
    p = os.path.join(d, rel)
    if not os.path.exists(p):
        pytest.fail(f"../shared is there but lacks {rel}")
    return p


def tool(name):
    """A C++ tool of the build tree ($PCL_HFL_BIN); skip when no build tree was given."""
    bin_dir = os.environ.get("PCL_HFL_BIN")
    if not bin_dir:
        pytest.skip(f"PCL_HFL_BIN is not set: skipping the comparison with {name}")
    path = os.path.join(bin_dir, name)
    if not os.access(path, os.X_OK):
        pytest.fail(f"PCL_HFL_BIN={bin_dir} has no {name}")
    return path


def run_tool(name, *args, check=True):
    """Runs a tool of the build tree. pcl_hfl_describe gets this process's thread count unless the arguments give
    one: descriptors are bit-identical at the same thread count (README, Threads), and the environment's
    OMP_NUM_THREADS is not to be trusted (dask.distributed's LocalCluster sets it to 1 in its parent)."""
    args = list(map(str, args))
    if name == "pcl_hfl_describe" and "--threads" not in args:
        args = ["--threads", str(pcl_hfl.get_num_threads())] + args
    r = subprocess.run([tool(name), *args], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"{name} {' '.join(map(str, args))} failed ({r.returncode}): {r.stderr}")
    return r


def bits(a):
    """The bit pattern of a float32 array: equality of these is equality bit for bit (NaN, -0 included)."""
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@pytest.fixture(scope="session")
def model():
    return pcl_hfl.Model()


@pytest.fixture(scope="session")
def hku_scans():
    """The 314 HKU Livox keyframes, in order."""
    scans = os.path.join(require_shared("data/hku_livox_loop1"), "scans")
    return [os.path.join(scans, f) for f in sorted(os.listdir(scans)) if f.endswith(".pcd")]


@pytest.fixture(scope="session")
def hku_poses():
    """world_T_sensor (4 x 4) of every HKU keyframe (KITTI rows)."""
    rows = np.loadtxt(os.path.join(require_shared("data/hku_livox_loop1"), "optimized_poses.txt"))
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :4] = rows.reshape(-1, 3, 4)
    return poses


@pytest.fixture(scope="session")
def hku_cli(tmp_path_factory, hku_scans):
    """pcl_hfl_describe's combined database of every 4th HKU keyframe (79 of them): (paths, .desc file)."""
    out = tmp_path_factory.mktemp("hku_cli")
    paths = hku_scans[::4]
    listing = out / "list.txt"
    listing.write_text("\n".join(paths) + "\n")
    run_tool("pcl_hfl_describe", "-q", "--combine", "--list", listing, out / "db.desc")
    return paths, str(out / "db.desc")
