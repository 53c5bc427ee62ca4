// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file place_recognition_metrics.h The official HOTFormerLoc/MinkLoc3D retrieval metrics (`get_recall` in
 *  eval/pnv_evaluate.py), as plain functions over ranked results. */
#include <cstddef>
#include <vector>

namespace pcl_hfl {
namespace evaluation {

/** The official code retrieves this many neighbours per query. */
constexpr int kNumNeighbours = 25;

/** Python 3 round(): halfway cases go to the even integer. */
long long pythonRound(double x);

/** max(int(round(database_size / 100)), 1): the "1%" cut-off (before the official top-25 truncation). */
std::size_t onePercentThreshold(std::size_t database_size);

/** Metrics of one (database, query) pair, in percent. */
struct RecallMetrics {
  std::vector<double> recall_at_n;    ///< AR@1..AR@25
  double recall_at_one_percent = 0;   ///< AR@1%
  double mrr = 0;                     ///< mean reciprocal rank over queries with a hit in the top 25
  std::size_t num_queries = 0;        ///< queries given
  std::size_t num_evaluated = 0;      ///< queries with at least one true neighbour (the others are skipped)
};

/** `get_recall`: `retrieved[q]` holds the database rows returned for query q, closest first (the first 25 are
 *  used); `true_neighbours[q]` the rows within the true-positive radius. Queries with no true neighbour are not
 *  counted. AR@1% looks at the first min(onePercentThreshold, 25) results, as the official code does (it only
 *  retrieves 25). With no evaluated query (or no hit for MRR) the figure is NaN, as numpy's would be. With
 *  \p first_true_rank, each query's 1-based rank of its first true neighbour among those 25 (0: none). */
RecallMetrics computeRecall(const std::vector<std::vector<std::size_t>>& retrieved,
                            const std::vector<std::vector<std::size_t>>& true_neighbours, std::size_t database_size,
                            std::vector<int>* first_true_rank = nullptr);

/** Element-wise mean: how `evaluate_dataset` combines pairs (AR@N summed / pair count, AR@1% and MRR averaged) and
 *  how the "average" row combines locations, over the parts that evaluated a query: a part without one (two runs
 *  that never meet) is all nan, which the official mean would spread to the whole table. Likewise MRR is the mean
 *  over the parts that have one (a part whose queries all missed the top 25 has none). Counts are summed over all
 *  parts; with no part evaluated the figures are nan. */
RecallMetrics meanMetrics(const std::vector<RecallMetrics>& parts);

}  // namespace evaluation
}  // namespace pcl_hfl
