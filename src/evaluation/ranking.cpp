// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/evaluation/ranking.h>

#include <algorithm>
#include <string>

#include <pcl_hfl/exceptions.h>

#include "retrieval/exact_search.h"

namespace pcl_hfl {
namespace evaluation {

namespace {
constexpr std::size_t kQueryBlock = 1024;  // bounds the candidate lists held at once
}

std::vector<std::vector<std::size_t>> rankExact(const float* database, std::size_t database_size,
                                                const float* queries, std::size_t num_queries, int descriptor_size,
                                                std::size_t k, const CandidateFilter& excluded,
                                                std::size_t max_excluded) {
  if (descriptor_size <= 0) throw InvalidInputError("ranking: descriptor size must be positive");
  std::vector<std::vector<std::size_t>> out(num_queries);
  const std::size_t fetch = std::min(database_size, k + max_excluded);
  if (fetch == 0 || k == 0) return out;
  const std::vector<float> norms = retrieval::detail::squaredNorms(database, database_size, descriptor_size);
  for (std::size_t q0 = 0; q0 < num_queries; q0 += kQueryBlock) {
    const std::size_t nq = std::min(kQueryBlock, num_queries - q0);
    const auto found = retrieval::detail::exactKnn(database, norms.data(), database_size, descriptor_size,
                                                   queries + q0 * static_cast<std::size_t>(descriptor_size), nq, fetch);
    for (std::size_t q = 0; q < nq; ++q) {
      auto& ids = out[q0 + q];
      for (const auto& c : found[q]) {
        if (excluded && excluded(q0 + q, c.index)) continue;
        ids.push_back(c.index);
        if (ids.size() == k) break;
      }
    }
  }
  return out;
}

}  // namespace evaluation
}  // namespace pcl_hfl
