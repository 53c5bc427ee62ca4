// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Exact k-NN over row-major float32 descriptors: ||q||^2 + ||x||^2 - 2 q.x, the dot products by blocked BLAS
// GEMM (GEMV for a single query), selection on each block while it is still in cache.
#include <cstddef>
#include <vector>

#include "retrieval/top_k.h"

namespace pcl_hfl {
namespace retrieval {
namespace detail {

/** Squared norms of `n` rows of `dim` floats. */
std::vector<float> squaredNorms(const float* rows, std::size_t n, int dim);

/** For each of `nq` queries, the k smallest squared distances among the `n` rows, ascending. */
std::vector<std::vector<Candidate>> exactKnn(const float* rows, const float* row_norms, std::size_t n, int dim,
                                             const float* queries, std::size_t nq, std::size_t k);

/** Exact squared distance between two vectors (direct differences, no cancellation). */
float squaredDistance(const float* a, const float* b, int dim);

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
