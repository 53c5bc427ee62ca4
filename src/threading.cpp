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

// OpenBLAS's thread controls, found at run time (once): without libopenblas0-pthread the symbols are absent.
struct BlasThreadControls {
  void (*set)(int) = reinterpret_cast<void (*)(int)>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  int (*get)() = reinterpret_cast<int (*)()>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
};
const BlasThreadControls& blasControls() {
  static const BlasThreadControls controls;
  return controls;
}
}  // namespace

namespace detail {
int blasThreads() { return blasControls().set && blasControls().get ? blasControls().get() : 0; }

void setBlasThreads(int threads) {
  if (blasControls().set) blasControls().set(threads);
}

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
  // fight for the cores (the full model on 2 cores: 8-14 s instead of ~0.65 s). OpenBLAS (training's and the exact
  // search's products) gets the cores and the model library keeps torch's element-wise ops on one thread; its
  // inference products run on its own threads with OpenBLAS held to one meanwhile (src/model/torch_threads.cpp).
  // Without OpenBLAS torch gets the threads.
  detail::setBlasThreads(n);
  std::lock_guard<std::mutex> lock(listenerMutex());
  for (const auto& listener : listeners()) listener(n, blasControls().set != nullptr);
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
