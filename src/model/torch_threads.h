#pragma once
// The model library's own thread counts, following pcl_hfl::setNumThreads (src/model/torch_threads.cpp).
namespace pcl_hfl {
namespace model {

/** Threads for the inference kernels and products (inference_kernels.cpp): pcl_hfl::getNumThreads(). */
int kernelThreads();

}  // namespace model
}  // namespace pcl_hfl
