#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Describing the HKU loop's 314 keyframes with pcl_hfl_describe and with pcl_hfl.cluster on LocalClusters of
workers x threads (docs/python.md, Scaling); the cluster's start-up is not counted.

    OMP_WAIT_POLICY=passive PYTHONPATH=build/python /usr/bin/python3 bench/python_cluster_scaling.py --bin build
"""
import argparse
import glob
import os
import shutil
import subprocess
import tempfile
import time

import distributed

import pcl_hfl.cluster

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=os.path.join(HERE, "..", "..", "shared", "data", "hku_livox_loop1", "scans"))
    p.add_argument("--bin", default=os.path.join(HERE, "..", "build"))
    p.add_argument("--configs", default="1x2,2x1", help="workers x threads, comma-separated")
    a = p.parse_args()
    scans = sorted(glob.glob(os.path.join(a.data, "*.pcd")))
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")

        def fresh():
            shutil.rmtree(out, ignore_errors=True)
            os.makedirs(out)

        fresh()
        t = time.perf_counter()
        subprocess.run([os.path.join(a.bin, "pcl_hfl_describe"), "-q", "--threads", "2", *scans, out], check=True)
        print(f"{len(scans)} clouds: pcl_hfl_describe --threads 2: {time.perf_counter() - t:.2f} s")
        for config in a.configs.split(","):
            workers, threads = map(int, config.split("x"))
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=40)
            client = distributed.Client(cluster)
            fresh()
            t = time.perf_counter()
            s = pcl_hfl.cluster.describe_on_cluster(client, [(scans, out)], threads=threads, chunk_size=32)
            first = time.perf_counter() - t
            t = time.perf_counter()
            again = pcl_hfl.cluster.describe_on_cluster(client, [(scans, out)], threads=threads, chunk_size=32)
            print(f"LocalCluster {workers} workers x {threads} threads: {first:.2f} s ({s['done']} done); "
                  f"resumed {time.perf_counter() - t:.2f} s ({again['skipped']} skipped)")
            client.close()
            cluster.close()


if __name__ == "__main__":  # the workers are spawned processes that import this file
    main()
