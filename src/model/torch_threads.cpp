// LibTorch's intra-op pool follows pcl_hfl::setNumThreads (see src/threading.cpp): one thread when OpenBLAS holds
// the cores for the network's matrix products, all of them otherwise.
#include <ATen/Parallel.h>

#include "threading_listeners.h"

namespace {
[[maybe_unused]] const bool registered = [] {
  pcl_hfl::detail::addThreadCountListener([](int threads, bool blas_has_threads) {
    at::set_num_threads(blas_has_threads ? 1 : threads);
  });
  return true;
}();
}  // namespace
