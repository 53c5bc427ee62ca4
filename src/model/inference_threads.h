// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The inference library's thread counts, following pcl_hfl::setNumThreads (src/model/inference_threads.cpp).
namespace pcl_hfl {
namespace model {

/** Threads for the inference kernels and products (inference_kernels.cpp): pcl_hfl::getNumThreads() while an
 *  InferenceThreadScope lives or OpenBLAS is absent, one otherwise (beside OpenBLAS's own threads). */
int kernelThreads();

/** While one lives (on any thread), OpenBLAS runs on one thread and the inference kernels on all of
 *  pcl_hfl::getNumThreads(): the forward's products are oneDNN's, in the libgomp team of kernelThreads(), and
 *  OpenBLAS's woken workers would spin (sched_yield) on the cores that team needs. Nested and concurrent scopes
 *  count: the first saves OpenBLAS's thread count, the last restores it. No-op without OpenBLAS. The creating
 *  thread's OpenMP default is one thread meanwhile: a product too small to split (one thread of ours) must not make
 *  oneDNN open a team of its own (its sgemm parallelises when called outside a parallel region), which cost the full
 *  model's coarse pyramid levels 5-10 ms per block. */

class InferenceThreadScope {
 public:
  InferenceThreadScope();
  ~InferenceThreadScope();
  InferenceThreadScope(const InferenceThreadScope&) = delete;
  InferenceThreadScope& operator=(const InferenceThreadScope&) = delete;

 private:
  int saved_omp_threads_;  ///< this thread's OpenMP default, restored on leaving
};

}  // namespace model
}  // namespace pcl_hfl
