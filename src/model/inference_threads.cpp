// SPDX-License-Identifier: BSD-3-Clause
// The inference library's threads, following pcl_hfl::setNumThreads (see src/threading.cpp). The forward's matrix
// products and kernels (inference_kernels.cpp: oneDNN's sgemm split by rows, attention, depth-wise conv) run in
// libgomp teams of all the threads while OpenBLAS has one (InferenceThreadScope). Outside a scope (the trainer's
// no-grad passes beside OpenBLAS's spinning workers) the kernels run on one thread: the compact model trained 15-20%
// slower on 2 threads with the kernels on both.
#include "model/inference_threads.h"

#include <atomic>
#include <mutex>

#include <omp.h>

#include "threading_listeners.h"

namespace pcl_hfl {
namespace model {

namespace {
std::atomic<int> g_threads{1};
std::atomic<bool> g_blas_has_threads{false};
// Scopes alive (InferenceThreadScope); read by kernelThreads without the mutex.
std::atomic<int> g_scope_depth{0};
std::mutex g_scope_mutex;
int g_saved_blas_threads = 0;

[[maybe_unused]] const bool registered = [] {
  pcl_hfl::detail::addThreadCountListener([](int threads, bool blas_has_threads) {
    g_threads = threads;
    g_blas_has_threads = blas_has_threads;
  });
  return true;
}();
}  // namespace

int kernelThreads() { return g_scope_depth > 0 || !g_blas_has_threads ? g_threads.load() : 1; }

InferenceThreadScope::InferenceThreadScope() : saved_omp_threads_(omp_get_max_threads()) {
  omp_set_num_threads(1);
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (g_scope_depth.fetch_add(1) > 0) return;
  g_saved_blas_threads = pcl_hfl::detail::blasThreads();
  if (g_saved_blas_threads > 1) pcl_hfl::detail::setBlasThreads(1);
}

InferenceThreadScope::~InferenceThreadScope() {
  omp_set_num_threads(saved_omp_threads_);
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (g_scope_depth.fetch_sub(1) > 1) return;
  if (g_saved_blas_threads > 1) pcl_hfl::detail::setBlasThreads(g_saved_blas_threads);
}

}  // namespace model
}  // namespace pcl_hfl
