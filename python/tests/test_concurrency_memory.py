# SPDX-License-Identifier: BSD-3-Clause
"""describe from several Python threads at once, and the memory of many calls."""
import os
import threading

import numpy as np

import pcl_hfl
from conftest import bits


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_concurrent_describe_from_python_threads_equals_sequential(model, hku_scans):
    clouds = [pcl_hfl.read_pcd(p) for p in hku_scans[40:48]]
    expected = [model.describe(c) for c in clouds]
    results, errors = {}, []

    def work(t):
        try:
            for round_ in range(3):
                for i in range(len(clouds)):
                    j = (i + t) % len(clouds)  # threads describe different clouds at the same moment
                    results[(t, round_, j)] = model.describe(clouds[j])
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 4 * 3 * len(clouds)
    for (t, round_, j), d in results.items():
        np.testing.assert_array_equal(bits(d), bits(expected[j]), err_msg=f"thread {t} round {round_} cloud {j}")


def test_the_gil_is_released_while_describing(model, hku_scans):
    # A Python thread keeps counting while another describes: with the GIL held it could not run at all.
    points = pcl_hfl.read_pcd(hku_scans[0])
    ticks = [0]
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks[0] += 1

    counter = threading.Thread(target=count)
    counter.start()
    before = ticks[0]
    for _ in range(5):
        model.describe(points)
    during = ticks[0] - before
    done.set()
    counter.join()
    assert during > 1000


def test_no_memory_growth_over_10000_describe_calls():
    # A tiny cloud on one thread, so 10,000 calls take seconds: what would leak per call (the descriptor array,
    # the converted input, the octree, an exception) is the same whatever the size.
    threads = pcl_hfl.get_num_threads()
    try:
        grown = rss_growth_over_calls(pcl_hfl.Model(random_weights=True, threads=1))
    finally:
        pcl_hfl.set_num_threads(threads)
    # 10,000 leaked descriptors alone would be 10 MB.
    assert grown < 2 * 1024 * 1024, f"RSS grew by {grown / 1e6:.1f} MB over 10,000 calls"


def rss_growth_over_calls(small):
    rng = np.random.default_rng(0)
    points = rng.uniform(-10, 10, (16, 3)).astype(np.float32)
    as_double = points.astype(np.float64)
    empty = np.zeros((0, 3), np.float32)
    for _ in range(500):  # warm-up: the allocator's and the kernels' buffers reach their size
        small.describe(points)
    start = rss_bytes()
    for i in range(10000):
        small.describe(points if i % 2 else as_double)
        if i % 100 == 0:
            try:
                small.describe(empty)
            except pcl_hfl.InvalidInputError:
                pass
    return rss_bytes() - start
