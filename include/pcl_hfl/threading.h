#pragma once
/** \file threading.h One place that decides how many threads pcl_hfl (OpenMP and LibTorch) uses. */

namespace pcl_hfl {

/** Set the thread count of the BLAS (OpenBLAS, which does the network's matrix products), of LibTorch where it
 *  parallelises itself.
 *  \param n threads; n <= 0 means: OMP_NUM_THREADS if set, else the number of cores.
 *  \return the count in effect. (LibTorch starts with 1 thread on some machines, so tools always call this.) */
int setNumThreads(int n);

/** The count in effect. */
int getNumThreads();

}  // namespace pcl_hfl
