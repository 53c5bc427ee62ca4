// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file threading.h One place that decides how many threads pcl_hfl (its kernels, OpenBLAS, LibTorch) uses. */
#include <string>

namespace pcl_hfl {

/** Set the thread count of the inference forward's kernels, of the BLAS (OpenBLAS: the exact search and training's
 *  products; a BLAS loaded later gets it then) and, when the training library is loaded, of LibTorch (one thread
 *  when OpenBLAS has the cores). The core's own OpenMP loops ask getNumThreads() in their num_threads clause:
 *  LibTorch resets OpenMP's default to its own count.
 *  \param n threads; n <= 0 means: OMP_NUM_THREADS if set, else the number of cores.
 *  \return the count in effect. (LibTorch starts with 1 thread on some machines, so tools always call this.) */
int setNumThreads(int n);

/** The count in effect. */
int getNumThreads();

/** The BLAS doing the matrix products, for benchmark reports: "OpenBLAS, <kernels> kernels" (plus a note when
 *  OPENBLAS_CORETYPE chose them: an AVX2 choice on an AVX-512 CPU halves the float32 GEMM rate, docs/benchmarks.md),
 *  or "not OpenBLAS". */
std::string blasDescription();

}  // namespace pcl_hfl
