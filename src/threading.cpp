#include <pcl_hfl/threading.h>

#include <cstdlib>
#include <thread>

#include <ATen/Parallel.h>
#include <omp.h>

namespace pcl_hfl {

int setNumThreads(int n) {
  if (n <= 0) {
    const char* env = std::getenv("OMP_NUM_THREADS");
    n = env ? std::atoi(env) : 0;
    if (n <= 0) n = static_cast<int>(std::thread::hardware_concurrency());
    if (n <= 0) n = 1;
  }
  at::set_num_threads(n);
  omp_set_num_threads(n);
  return n;
}

int getNumThreads() { return at::get_num_threads(); }

}  // namespace pcl_hfl
