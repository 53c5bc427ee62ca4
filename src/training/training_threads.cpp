// SPDX-License-Identifier: BSD-3-Clause
// LibTorch's intra-op pool follows pcl_hfl::setNumThreads (src/threading.cpp): one thread while OpenBLAS holds the
// cores (its products are training's), else the count in effect. LibTorch's element-wise ops beside OpenBLAS's
// spinning workers ran slower on two threads than on one.
#include <ATen/Parallel.h>

#include "threading_listeners.h"

namespace pcl_hfl {
namespace training {
namespace {

[[maybe_unused]] const bool registered = [] {
  pcl_hfl::detail::addThreadCountListener(
      [](int threads, bool blas_has_threads) { at::set_num_threads(blas_has_threads ? 1 : threads); });
  return true;
}();

}  // namespace
}  // namespace training
}  // namespace pcl_hfl
