#include <pcl_hfl/threading.h>

#include <atomic>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <dlfcn.h>

#include "threading_listeners.h"

namespace pcl_hfl {

namespace {
std::atomic<int> g_threads{1};

std::mutex& listenerMutex() {
  static std::mutex m;
  return m;
}
std::vector<detail::ThreadCountListener>& listeners() {
  static std::vector<detail::ThreadCountListener> l;
  return l;
}
}  // namespace

namespace detail {
void addThreadCountListener(ThreadCountListener listener) {
  std::lock_guard<std::mutex> lock(listenerMutex());
  listeners().push_back(listener);
}
}  // namespace detail

int setNumThreads(int n) {
  if (n <= 0) {
    const char* env = std::getenv("OMP_NUM_THREADS");
    n = env ? std::atoi(env) : 0;
    if (n <= 0) n = static_cast<int>(std::thread::hardware_concurrency());
    if (n <= 0) n = 1;
  }
  g_threads = n;
  // LibTorch's intra-op pool (libgomp) and OpenBLAS's own pthread pool both spin-wait, and on small machines they
  // fight for the cores (the full model on 2 cores: 8-14 s instead of ~0.65 s). The network is GEMM-bound, so when
  // OpenBLAS is the BLAS the cores go to it and the model library keeps torch's element-wise ops on one thread.
  // Found at run time: without libopenblas0-pthread the symbol is absent and torch gets the threads.
  using SetBlasThreads = void (*)(int);
  auto set_blas = reinterpret_cast<SetBlasThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set_blas) set_blas(n);
  std::lock_guard<std::mutex> lock(listenerMutex());
  for (const auto& listener : listeners()) listener(n, set_blas != nullptr);
  return n;
}

int getNumThreads() { return g_threads; }

std::string blasDescription() {
  using CoreName = char* (*)();
  const auto core_name = reinterpret_cast<CoreName>(dlsym(RTLD_DEFAULT, "gotoblas_corename"));
  const char* name = core_name ? core_name() : nullptr;
  if (!name) return "not OpenBLAS";
  const char* forced = std::getenv("OPENBLAS_CORETYPE");
  return std::string("OpenBLAS, ") + name + " kernels" +
         (forced && *forced ? std::string(" (OPENBLAS_CORETYPE=") + forced + ")" : std::string());
}

}  // namespace pcl_hfl
