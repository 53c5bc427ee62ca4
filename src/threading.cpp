#include <pcl_hfl/threading.h>

#include <atomic>
#include <cstdlib>
#include <thread>

#include <dlfcn.h>

#include <ATen/Parallel.h>

namespace pcl_hfl {

namespace {
std::atomic<int> g_threads{1};
}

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
  // OpenBLAS is the BLAS the cores go to it and torch's element-wise ops run on one thread. Found at run time:
  // without libopenblas0-pthread the symbol is absent and torch gets the threads.
  using SetBlasThreads = void (*)(int);
  auto set_blas = reinterpret_cast<SetBlasThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set_blas) {
    set_blas(n);
    at::set_num_threads(1);
  } else {
    at::set_num_threads(n);
  }
  return n;
}

int getNumThreads() { return g_threads; }

}  // namespace pcl_hfl
