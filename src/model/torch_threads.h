#pragma once
// The model library's own thread counts, following pcl_hfl::setNumThreads (src/model/torch_threads.cpp).
namespace pcl_hfl {
namespace model {

/** Threads for the inference kernels' loops (inference_kernels.cpp): one while OpenBLAS holds the cores. */
int kernelThreads();

}  // namespace model
}  // namespace pcl_hfl
