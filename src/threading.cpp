// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/threading.h>

#include <atomic>
#include <cstdlib>
#include <mutex>
#include <stdexcept>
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

std::mutex& blasMutex() {
  static std::mutex m;
  return m;
}
// The BLAS once loaded (by us or by a library such as LibTorch that links it); null until then.
std::atomic<const detail::BlasLibrary*> g_blas{nullptr};

/** The BLAS functions in the process, found by name; null members where absent (no OpenBLAS: no thread controls). */
detail::BlasLibrary findBlas(void* handle) {
  detail::BlasLibrary b;
  b.sgemm = reinterpret_cast<detail::BlasLibrary::Sgemm>(dlsym(handle, "cblas_sgemm"));
  b.sgemv = reinterpret_cast<detail::BlasLibrary::Sgemv>(dlsym(handle, "cblas_sgemv"));
  b.set_threads = reinterpret_cast<void (*)(int)>(dlsym(handle, "openblas_set_num_threads"));
  b.get_threads = reinterpret_cast<int (*)()>(dlsym(handle, "openblas_get_num_threads"));
  b.core_name = reinterpret_cast<char* (*)()>(dlsym(handle, "gotoblas_corename"));
  return b;
}

/** The BLAS if some library already brought it in: nothing is loaded. */
const detail::BlasLibrary* loadedBlas() {
  if (const auto* b = g_blas.load()) return b;
  std::lock_guard<std::mutex> lock(blasMutex());
  if (const auto* b = g_blas.load()) return b;
  const detail::BlasLibrary found = findBlas(RTLD_DEFAULT);
  if (!found.sgemm) return nullptr;
  g_blas = new detail::BlasLibrary(found);  // lives as long as the process
  return g_blas.load();
}
}  // namespace

namespace detail {

const BlasLibrary& blas() {
  if (const auto* b = loadedBlas()) return *b;
  {
    std::lock_guard<std::mutex> lock(blasMutex());
    if (!g_blas.load()) {
      // libblas.so.3 is the system's BLAS (Debian's alternatives: OpenBLAS with libopenblas0-pthread).
      void* handle = dlopen("libblas.so.3", RTLD_NOW | RTLD_GLOBAL);
      BlasLibrary b = handle ? findBlas(handle) : BlasLibrary();
      if (!b.sgemm || !b.sgemv)
        throw std::runtime_error(std::string("no BLAS library (libblas.so.3 with cblas_sgemm): ") +
                                 (handle ? "it lacks the CBLAS functions" : dlerror()));
      if (b.set_threads) b.set_threads(g_threads);
      g_blas = new BlasLibrary(b);
    }
  }
  // Loaded now: the libraries that follow the thread count learn that OpenBLAS has the threads.
  std::lock_guard<std::mutex> lock(listenerMutex());
  for (const auto& listener : listeners()) listener(g_threads, g_blas.load()->set_threads != nullptr);
  return *g_blas.load();
}

int blasThreads() {
  const auto* b = loadedBlas();
  return b && b->set_threads && b->get_threads ? b->get_threads() : 0;
}

void setBlasThreads(int threads) {
  const auto* b = loadedBlas();
  if (b && b->set_threads) b->set_threads(threads);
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
  // search's products) gets the cores and the training library keeps torch's element-wise ops on one thread; the
  // inference products run on their own threads with OpenBLAS held to one meanwhile (src/model/inference_threads.cpp).
  // A BLAS loaded later (the exact search loads it on first use) gets the count then.
  detail::setBlasThreads(n);
  const auto* b = loadedBlas();
  std::lock_guard<std::mutex> lock(listenerMutex());
  for (const auto& listener : listeners()) listener(n, b && b->set_threads);
  return n;
}

int getNumThreads() { return g_threads; }

std::string blasDescription() {
  const auto& b = detail::blas();
  const char* name = b.core_name ? b.core_name() : nullptr;
  if (!name) return "not OpenBLAS";
  const char* forced = std::getenv("OPENBLAS_CORETYPE");
  return std::string("OpenBLAS, ") + name + " kernels" +
         (forced && *forced ? std::string(" (OPENBLAS_CORETYPE=") + forced + ")" : std::string());
}

}  // namespace pcl_hfl
