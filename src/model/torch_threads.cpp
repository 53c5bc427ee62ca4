// The model library's threads, following pcl_hfl::setNumThreads (see src/threading.cpp). The inference forward's
// matrix products and kernels (inference_kernels.cpp: oneDNN's sgemm split by rows, attention, depth-wise conv) run
// in libgomp teams of all the threads, and OpenBLAS gets one thread while they do (InferenceThreadScope). LibTorch's
// own element-wise ops stay on one thread while OpenBLAS holds the cores (training's products): two spin-waiting
// pools on one pair of cores fought (the full model 0.73-0.80 s per cloud instead of 0.51-0.58 s). LibTorch's ops on
// two threads beside our kernels were slower still, also with OpenBLAS on one thread (0.30-0.41 s instead of
// 0.13-0.17 s, 2026-12-18): they stay on one.
#include "model/torch_threads.h"

#include <atomic>
#include <mutex>

#include <dlfcn.h>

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

namespace {
std::mutex g_scope_mutex;
int g_scope_depth = 0;
int g_saved_blas_threads = 0;

using SetBlasThreads = void (*)(int);
using GetBlasThreads = int (*)();
}  // namespace

InferenceThreadScope::InferenceThreadScope() {
  static const auto set = reinterpret_cast<SetBlasThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  static const auto get = reinterpret_cast<GetBlasThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (g_scope_depth++ > 0 || !set || !get) return;
  g_saved_blas_threads = get();
  if (g_saved_blas_threads > 1) set(1);
}

InferenceThreadScope::~InferenceThreadScope() {
  static const auto set = reinterpret_cast<SetBlasThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  std::lock_guard<std::mutex> lock(g_scope_mutex);
  if (--g_scope_depth > 0 || !set) return;
  if (g_saved_blas_threads > 1) set(g_saved_blas_threads);
}

}  // namespace model
}  // namespace pcl_hfl
