// The model library's threads, following pcl_hfl::setNumThreads (see src/threading.cpp). The inference forward's
// matrix products and kernels (inference_kernels.cpp: oneDNN's sgemm split by rows, attention, depth-wise conv) run
// in libgomp teams of all the threads while OpenBLAS has one (InferenceThreadScope). The no-grad passes inside
// training keep OpenBLAS's products and run the kernels on one thread: beside OpenBLAS's spinning workers, the
// compact model trained 15-20% slower on 2 threads with our products and kernels on both. LibTorch's own element-wise ops
// stay on one thread while OpenBLAS holds the cores; on two threads beside our kernels they were slower still, also
// with OpenBLAS on one thread (0.30-0.41 s instead of 0.13-0.17 s per cloud, 2026-12-18).
#include "model/torch_threads.h"

#include <atomic>
#include <mutex>

#include <ATen/Parallel.h>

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
    at::set_num_threads(blas_has_threads ? 1 : threads);
    g_threads = threads;
    g_blas_has_threads = blas_has_threads;
  });
  return true;
}();
}  // namespace

int kernelThreads() { return g_scope_depth > 0 || !g_blas_has_threads ? g_threads.load() : 1; }

bool inferenceScopeActive() { return g_scope_depth > 0; }

InferenceThreadScope::InferenceThreadScope() {
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (g_scope_depth.fetch_add(1) > 0) return;
  g_saved_blas_threads = pcl_hfl::detail::blasThreads();
  if (g_saved_blas_threads > 1) pcl_hfl::detail::setBlasThreads(1);
}

InferenceThreadScope::~InferenceThreadScope() {
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (g_scope_depth.fetch_sub(1) > 1) return;
  if (g_saved_blas_threads > 1) pcl_hfl::detail::setBlasThreads(g_saved_blas_threads);
}

}  // namespace model
}  // namespace pcl_hfl
