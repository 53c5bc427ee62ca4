#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Figures of the Python package (docs/python.md): import time, and describe()'s cost over the C++ call it wraps.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py [--cloud CLOUD] [--threads 2] [--bin build]

Import time: `import pcl_hfl` in fresh interpreters (median of --imports). describe(): rounds that alternate a
Python loop of model.describe(points) with the same number of library calls timed inside C++
(Model._time_describe: preparation + octree + network, no argument conversion, no GIL), in one process on one cloud;
and pcl_hfl_bench's median for the same cloud and model (the tool allocates through jemalloc, the interpreter
through glibc's malloc) when --bin is given.
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_CLOUD = os.path.join(HERE, "..", "..", "shared", "data", "pcd_samples", "cs_wild_places",
                             "karawatha_submap_gnd_2.voxel0.8.pcd")


def import_seconds(n):
    code = "import time; t = time.perf_counter(); import pcl_hfl; print(time.perf_counter() - t)"
    return [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
            for _ in range(n)]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cloud", default=DEFAULT_CLOUD)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--rounds", type=int, default=15)
    p.add_argument("--calls", type=int, default=20, help="describe calls per round and side")
    p.add_argument("--imports", type=int, default=15)
    p.add_argument("--bin", help="the build folder with pcl_hfl_bench, for the tool's figure")
    a = p.parse_args()

    imports = import_seconds(a.imports)
    import pcl_hfl

    model = pcl_hfl.Model(threads=a.threads)
    points = pcl_hfl.read_pcd(a.cloud)
    for _ in range(a.calls):  # warm-up: buffers, caches, thread pools
        model.describe(points)
    python_side, cpp_side = [], []
    for _ in range(a.rounds):
        t = time.perf_counter()
        for _ in range(a.calls):
            model.describe(points)
        python_side.append((time.perf_counter() - t) / a.calls)
        cpp_side.append(model._time_describe(points, a.calls))
    py_med, cpp_med = statistics.median(python_side), statistics.median(cpp_side)
    print(f"python {sys.version.split()[0]}, pcl_hfl from {os.path.dirname(pcl_hfl.__file__)}")
    print(f"import pcl_hfl: median {statistics.median(imports) * 1e3:.1f} ms, "
          f"min {min(imports) * 1e3:.1f} ms, max {max(imports) * 1e3:.1f} ms ({a.imports} fresh interpreters)")
    print(f"cloud {a.cloud}: {len(points)} points; default model, {pcl_hfl.get_num_threads()} threads; "
          f"{a.rounds} alternating rounds of {a.calls} calls")
    print(f"Model.describe (Python): median {py_med * 1e3:.2f} ms/call "
          f"(min {min(python_side) * 1e3:.2f}, max {max(python_side) * 1e3:.2f})")
    print(f"the C++ calls it makes:  median {cpp_med * 1e3:.2f} ms/call "
          f"(min {min(cpp_side) * 1e3:.2f}, max {max(cpp_side) * 1e3:.2f})")
    print(f"overhead: {100 * (py_med / cpp_med - 1):+.1f} % of the median, "
          f"{(py_med - cpp_med) * 1e6:+.0f} us/call")
    if a.bin:
        out = subprocess.run([os.path.join(a.bin, "pcl_hfl_bench"), "--cloud", a.cloud, "--model-config",
                              os.path.join(HERE, "..", "models", "default.cfg"), "--weights",
                              os.path.join(HERE, "..", "models", "default.pth"), "--runs", "100", "--warmup", "20",
                              "--threads", str(a.threads)], capture_output=True, text=True, check=True).stdout
        line = next(l for l in out.splitlines() if l.startswith("median seconds"))
        print("pcl_hfl_bench (jemalloc): " + line)


if __name__ == "__main__":
    main()
