// The model library's threads, following pcl_hfl::setNumThreads (see src/threading.cpp). The inference forward's
// matrix products and kernels (inference_kernels.cpp: oneDNN's sgemm split by rows, attention, depth-wise conv) run
// in libgomp teams of all the threads. LibTorch's own element-wise ops stay on one thread while OpenBLAS holds the
// cores (training's products and a few small ones): two spin-waiting pools on one pair of cores fought (the full
// model 0.73-0.80 s per cloud instead of 0.51-0.58 s; with LibTorch's ops on two threads beside the products of
// inference_kernels.cpp, 0.58 s instead of 0.23 s: docs/benchmarks.md).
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
    at::set_num_threads(blas_has_threads ? 1 : threads);
    g_kernel_threads = threads;
  });
  return true;
}();
}  // namespace

int kernelThreads() { return g_kernel_threads; }

}  // namespace model
}  // namespace pcl_hfl
