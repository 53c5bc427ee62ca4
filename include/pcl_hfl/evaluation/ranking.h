// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file ranking.h The one exact ranking behind the evaluation protocol (pcl_hfl_eval) and the trainer's validation:
 *  exact L2 over float32 descriptors, as the official evaluation's flat index computes it. */
#include <cstddef>
#include <functional>
#include <vector>

namespace pcl_hfl {
namespace evaluation {

/** True when database row `row` may not be retrieved for query `query` (same run, time window, itself). */
using CandidateFilter = std::function<bool(std::size_t query, std::size_t row)>;

/** For each of the `num_queries` row-major queries, the ids of its `k` nearest rows among `database_size` database
 *  rows (exact L2, closest first, ties by row), leaving out the rows `excluded` rejects. `max_excluded` bounds how
 *  many rows any one query excludes: that many more are fetched, so k remain. Queries run in blocks, so memory stays
 *  bounded for large sets. \throws InvalidInputError for a non-positive descriptor size. */
std::vector<std::vector<std::size_t>> rankExact(const float* database, std::size_t database_size,
                                                const float* queries, std::size_t num_queries, int descriptor_size,
                                                std::size_t k, const CandidateFilter& excluded = CandidateFilter(),
                                                std::size_t max_excluded = 0);

}  // namespace evaluation
}  // namespace pcl_hfl
