// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// How libraries above the core (the inference kernels, LibTorch's pool in training) follow pcl_hfl::setNumThreads
// without the core linking them, and the core's BLAS.
namespace pcl_hfl {
namespace detail {

/** Called by setNumThreads with the count in effect and whether OpenBLAS took the threads. */
using ThreadCountListener = void (*)(int threads, bool blas_has_threads);
void addThreadCountListener(ThreadCountListener listener);

/** The system BLAS (libblas.so.3), loaded on first use: OpenBLAS starts a pool of threads that spin for ~0.1 s when
 *  it loads, which a process that never searches (describing) should not pay. Thread controls are null where the
 *  BLAS is not OpenBLAS. \throws std::runtime_error if no BLAS with CBLAS can be loaded. */
struct BlasLibrary {
  using Sgemm = void (*)(int order, int transa, int transb, int m, int n, int k, float alpha, const float* a, int lda,
                         const float* b, int ldb, float beta, float* c, int ldc);
  using Sgemv = void (*)(int order, int trans, int m, int n, float alpha, const float* a, int lda, const float* x,
                         int incx, float beta, float* y, int incy);
  Sgemm sgemm = nullptr;
  Sgemv sgemv = nullptr;
  void (*set_threads)(int) = nullptr;
  int (*get_threads)() = nullptr;
  char* (*core_name)() = nullptr;
};
const BlasLibrary& blas();

/** OpenBLAS's thread count: 0 where no OpenBLAS is loaded yet or the BLAS is another (then setBlasThreads does
 *  nothing). Neither loads the BLAS. */
int blasThreads();
void setBlasThreads(int threads);

}  // namespace detail
}  // namespace pcl_hfl
