#pragma once
// The model library's own thread counts, following pcl_hfl::setNumThreads (src/model/torch_threads.cpp).
namespace pcl_hfl {
namespace model {

/** Threads for the inference kernels and products (inference_kernels.cpp): pcl_hfl::getNumThreads() while an
 *  InferenceThreadScope lives or OpenBLAS is absent, one otherwise (beside OpenBLAS's own threads). */
int kernelThreads();

/** While one lives (on any thread), OpenBLAS runs on one thread. The inference forward's products are oneDNN's, in
 *  the libgomp team of kernelThreads(); a few small LibTorch products still reach OpenBLAS, whose woken workers then
 *  spin (sched_yield) on the cores that team needs: 0.18 instead of 0.13 s per cloud for the full model in bf16
 *  (docs/benchmarks.md). Nested and concurrent scopes count: the first saves OpenBLAS's thread count, the last
 *  restores it. No-op without OpenBLAS. */
/** Whether an InferenceThreadScope lives: the forward then multiplies with its own products (inference_kernels.h);
 *  other passes without autograd (inside training) keep LibTorch's, i.e. OpenBLAS's threads. */
bool inferenceScopeActive();

class InferenceThreadScope {
 public:
  InferenceThreadScope();
  ~InferenceThreadScope();
  InferenceThreadScope(const InferenceThreadScope&) = delete;
  InferenceThreadScope& operator=(const InferenceThreadScope&) = delete;
};

}  // namespace model
}  // namespace pcl_hfl
