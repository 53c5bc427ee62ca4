#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Install what pcl_hfl needs from Debian bookworm, only what is missing. Idempotent; needs root (or sudo).
# PCL_HFL_WITHOUT_TORCH=1: everything but LibTorch (for a build with -DPCL_HFL_BUILD_TRAINING=OFF).
set -euo pipefail
PACKAGES=(build-essential cmake pkg-config libpcl-dev libflann-dev libboost-program-options-dev
          libeigen3-dev libgtest-dev nlohmann-json3-dev zlib1g-dev
          # the inference forward's matrix products (oneDNN's sgemm and bf16 GEMM, 2x OpenBLAS's AVX2 kernels on an
          # AVX-512 CPU, independent of OPENBLAS_CORETYPE)
          libdnnl-dev
          # XXH3 digests of weights files (the model identity)
          libxxhash-dev
          # CRC-32 of weights files, .desc files and indexes (3x zlib's)
          libdeflate-dev
          # the allocator of the tools that run the network (faster start-up and forward than glibc's malloc)
          libjemalloc-dev
          # the lidar simulator's ray tracer (pcl_hfl::simulation)
          libembree-dev
          # the faiss search mode: IVF-PQ with OPQ, HNSW, on-disk inverted lists (maps of 10-100M descriptors)
          libfaiss-dev
          # the tests run shards of batch_index.sh through GNU parallel, as on many machines (docs/retrieval.md)
          parallel
          # ROS 2 bags (.db3) are SQLite databases (pcl_hfl::bags)
          libsqlite3-dev
          # ROS 1 bags (.bag) through rosbag_storage, without a ROS install (pcl_hfl::bags; optional: PCL_HFL_WITH_ROSBAG)
          librosbag-storage-dev
          # test_bags writes ROS 1 bags with the reference writer (test/make_bags.py)
          python3-rosbag python3-sensor-msgs python3-nav-msgs python3-tf2-msgs python3-geometry-msgs
          # the tests check our .pth/.ckpt files the way Python's torch.load reads them (test/torch_archive_check.py)
          python3
          # cblas.h and libblas.so for the exact descriptor search (the run-time BLAS is OpenBLAS, below)
          libblas-dev
          # LibTorch falls back to Debian's reference BLAS without this: matrix products ~20x slower.
          libopenblas0-pthread
          # the Python package (python/: pybind11 over the inference library, numpy arrays in and out), its pytest
          # suite, and the cluster fan-out of describing over dask.distributed (python/pcl_hfl/cluster.py)
          python3-dev python3-pybind11 python3-numpy python3-pytest python3-distributed python3-venv python3-pip
          # the fuzz targets of the readers (scripts/fuzz.sh: libFuzzer, the sanitizers, OpenMP for clang)
          clang-14 libclang-rt-14-dev libomp-14-dev)
# the training library (pcl_hfl_train, the trainer, the autograd network the inference forward is tested against)
[ "${PCL_HFL_WITHOUT_TORCH:-0}" = 1 ] || PACKAGES+=(libtorch-dev)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all packages present" >&2
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install_deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
