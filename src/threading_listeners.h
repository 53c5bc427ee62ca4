#pragma once
// How libraries above the core (LibTorch's pool in the model library) follow pcl_hfl::setNumThreads without the core
// linking them.
namespace pcl_hfl {
namespace detail {

/** Called by setNumThreads with the count in effect and whether OpenBLAS took the threads. */
using ThreadCountListener = void (*)(int threads, bool blas_has_threads);
void addThreadCountListener(ThreadCountListener listener);

/** OpenBLAS's thread count, found at run time: 0 where OpenBLAS is not the BLAS (then setBlasThreads does nothing). */
int blasThreads();
void setBlasThreads(int threads);

}  // namespace detail
}  // namespace pcl_hfl
