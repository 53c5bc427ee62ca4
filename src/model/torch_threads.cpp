// LibTorch's intra-op pool and the inference kernels' OpenMP loops follow pcl_hfl::setNumThreads (see
// src/threading.cpp): one thread each while OpenBLAS holds the cores for the network's matrix products, all of them
// otherwise. Between two products an OpenMP team's workers spin-wait (libgomp's default policy) on the cores that
// OpenBLAS's threads need next: with the kernels on both of 2 cores the full model took 0.73-0.80 s per cloud and
// the default-size model 0.151 s, with them on one 0.51-0.58 s and 0.049 s (docs/benchmarks.md).
#include "model/torch_threads.h"

#include <atomic>

#include <ATen/Parallel.h>

#include "threading_listeners.h"

namespace pcl_hfl {
namespace model {

namespace {
std::atomic<int> g_kernel_threads{1};

[[maybe_unused]] const bool registered = [] {
  pcl_hfl::detail::addThreadCountListener([](int threads, bool blas_has_threads) {
    const int own = blas_has_threads ? 1 : threads;
    at::set_num_threads(own);
    g_kernel_threads = own;
  });
  return true;
}();
}  // namespace

int kernelThreads() { return g_kernel_threads; }

}  // namespace model
}  // namespace pcl_hfl
