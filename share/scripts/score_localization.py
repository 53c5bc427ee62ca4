#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Scores localized poses (a TUM trajectory, as `pcl_hfl_query --verify --format tum` writes) against the true
trajectory: how many queries were localized, how many within the translation / rotation bounds, and the errors.

Usage: score_localization.py LOCALIZED.tum TRUTH [--times times.txt] [--max-error-m 2] [--max-error-deg 5]
                             [--queries N]
TRUTH is a TUM trajectory, or a KITTI pose file with --times (line i at time i of times.txt). A localized pose is
paired with the truth at the same time (to 1 ms). --queries N: how many queries were asked (for the fraction).
Exit status: 0 scored, 1 unreadable input or a time without a true pose, 2 bad usage."""
import argparse
import math
import sys

import numpy as np


def quat_to_matrix(qx, qy, qz, qw):
    q = np.array([qw, qx, qy, qz], dtype=float)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_tum(path):
    out = []
    for line in open(path):
        f = line.replace(",", " ").split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) != 8:
            raise ValueError(f"{path}: expected 8 numbers per line (TUM), got {len(f)}")
        v = [float(x) for x in f]
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(*v[4:8])
        t[:3, 3] = v[1:4]
        out.append((v[0], t))
    return out


def read_kitti(path, times_path):
    times = [float(l) for l in open(times_path) if l.strip()]
    poses = []
    for line in open(path):
        if not line.strip():
            continue
        v = [float(x) for x in line.split()]
        if len(v) != 12:
            raise ValueError(f"{path}: expected 12 numbers per line (KITTI)")
        t = np.eye(4)
        t[:3, :4] = np.array(v).reshape(3, 4)
        poses.append(t)
    if len(times) != len(poses):
        raise ValueError(f"{times_path}: {len(times)} times for {len(poses)} poses")
    return list(zip(times, poses))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("localized")
    ap.add_argument("truth")
    ap.add_argument("--times")
    ap.add_argument("--max-error-m", type=float, default=2.0)
    ap.add_argument("--max-error-deg", type=float, default=5.0)
    ap.add_argument("--queries", type=int)
    a = ap.parse_args()
    try:
        got = read_tum(a.localized)
        truth = read_kitti(a.truth, a.times) if a.times else read_tum(a.truth)
    except (OSError, ValueError) as e:
        print(f"score_localization.py: error: {e}", file=sys.stderr)
        return 1
    times = np.array([t for t, _ in truth])
    dt, dr = [], []
    for t, pose in got:
        i = int(np.argmin(np.abs(times - t)))
        if abs(times[i] - t) > 1e-3:
            print(f"score_localization.py: error: no true pose at time {t}", file=sys.stderr)
            return 1
        err = np.linalg.inv(truth[i][1]) @ pose
        dt.append(float(np.linalg.norm(err[:3, 3])))
        c = max(-1.0, min(1.0, (np.trace(err[:3, :3]) - 1) / 2))
        dr.append(math.degrees(math.acos(c)))
    dt, dr = np.array(dt), np.array(dr)
    right = int(np.sum((dt <= a.max_error_m) & (dr <= a.max_error_deg)))
    asked = f" of {a.queries} queries" if a.queries else ""
    print(f"localized {len(got)}{asked}; within {a.max_error_m:g} m / {a.max_error_deg:g} deg: {right}"
          f" (precision {right / max(len(got), 1):.3f})")
    if len(got):
        good = (dt <= a.max_error_m) & (dr <= a.max_error_deg)
        print(f"error of those within: translation median {np.median(dt[good]) if good.any() else float('nan'):.3f} m,"
              f" 95% {np.percentile(dt[good], 95) if good.any() else float('nan'):.3f} m; rotation median"
              f" {np.median(dr[good]) if good.any() else float('nan'):.3f} deg,"
              f" 95% {np.percentile(dr[good], 95) if good.any() else float('nan'):.3f} deg")
        if not good.all():
            print(f"outside: {np.sum(~good)} (largest {dt.max():.2f} m, {dr.max():.2f} deg)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
