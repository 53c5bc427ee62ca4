// SPDX-License-Identifier: BSD-3-Clause
#include "retrieval/exact_search.h"

#include "threading_listeners.h"

#include <algorithm>

#include <cblas.h>  // the enums; the functions come from detail::blas()

namespace pcl_hfl {
namespace retrieval {
namespace detail {

namespace {
// 512 queries x 8192 rows of dot products = 16 MiB per block: large enough for GEMM efficiency, small enough to be
// scanned for selection right after it is produced.
constexpr std::size_t kQueryBlock = 512;
constexpr std::size_t kRowBlock = 8192;
constexpr std::size_t kRowBlockSingle = 65536;
}  // namespace

std::vector<float> squaredNorms(const float* rows, std::size_t n, int dim) {
  std::vector<float> norms(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float* r = rows + i * dim;
    float s = 0.0f;
    for (int d = 0; d < dim; ++d) s += r[d] * r[d];
    norms[i] = s;
  }
  return norms;
}

float squaredDistance(const float* a, const float* b, int dim) {
  float s = 0.0f;
  for (int d = 0; d < dim; ++d) {
    const float t = a[d] - b[d];
    s += t * t;
  }
  return s;
}

std::vector<std::vector<Candidate>> exactKnn(const float* rows, const float* row_norms, std::size_t n, int dim,
                                             const float* queries, std::size_t nq, std::size_t k) {
  std::vector<std::vector<Candidate>> out(nq);
  if (n == 0 || nq == 0 || k == 0) return out;
  k = std::min(k, n);
  const std::vector<float> qnorms = squaredNorms(queries, nq, dim);
  const std::size_t row_block = nq == 1 ? kRowBlockSingle : kRowBlock;
  std::vector<float> dots(std::min(nq, kQueryBlock) * std::min(n, row_block));
  const pcl_hfl::detail::BlasLibrary& blas = pcl_hfl::detail::blas();
  for (std::size_t q0 = 0; q0 < nq; q0 += kQueryBlock) {
    const std::size_t qb = std::min(kQueryBlock, nq - q0);
    std::vector<TopK> sel(qb, TopK(k));
    for (std::size_t r0 = 0; r0 < n; r0 += row_block) {
      const std::size_t rb = std::min(row_block, n - r0);
      // dots[q * rb + r] = -2 q.x_r, so each query's distances are contiguous for the selection below.
      if (qb == 1)
        blas.sgemv(CblasRowMajor, CblasNoTrans, static_cast<int>(rb), dim, -2.0f, rows + r0 * dim, dim,
                    queries + q0 * dim, 1, 0.0f, dots.data(), 1);
      else
        blas.sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, static_cast<int>(qb), static_cast<int>(rb), dim, -2.0f,
                    queries + q0 * dim, dim, rows + r0 * dim, dim, 0.0f, dots.data(), static_cast<int>(rb));
      const float* norms = row_norms + r0;
#pragma omp parallel for schedule(static) if (qb > 1)
      for (std::ptrdiff_t q = 0; q < static_cast<std::ptrdiff_t>(qb); ++q) {
        const float* d = dots.data() + q * rb;
        const float qn = qnorms[q0 + q];
        TopK& s = sel[q];
        float worst = s.worst();
        for (std::size_t r = 0; r < rb; ++r) {
          const float dist = norms[r] + qn + d[r];
          if (dist < worst) {
            s.push(std::max(dist, 0.0f), r0 + r);
            worst = s.worst();
          }
        }
      }
    }
    // The GEMM form |q|^2 + |x|^2 - 2 q.x cancels badly for near-identical vectors (an exact self-match came out as
    // 4.9e-4); the k winners get their distance recomputed from the differences and are re-sorted.
    for (std::size_t q = 0; q < qb; ++q) {
      std::vector<Candidate> c = sel[q].take();
      for (auto& cand : c) cand.dist = squaredDistance(queries + (q0 + q) * dim, rows + cand.index * dim, dim);
      std::sort(c.begin(), c.end());
      out[q0 + q] = std::move(c);
    }
  }
  return out;
}

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
