// SPDX-License-Identifier: BSD-3-Clause
#include "training/validation_ranking.h"

#include <algorithm>
#include <utility>

#include <pcl_hfl/evaluation/place_recognition_metrics.h>
#include <pcl_hfl/evaluation/ranking.h>
#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace training {

ValidationResult rankValidation(const std::vector<float>& queries, const std::vector<float>& database, int dim,
                                const std::vector<datasets::ManifestEntry>& entries, const ValidationRankingOptions& options) {
  const std::size_t n = entries.size();
  if (dim <= 0 || queries.size() != n * dim || database.size() != n * dim)
    throw InvalidInputError("validation ranking: descriptors do not match the " + std::to_string(n) + " entries");
  // Candidates: every other validation cloud (optionally only those of other runs).
  auto excluded = [&](std::size_t q, std::size_t row) {
    return row == q || (options.skip_same_run && entries[row].run == entries[q].run);
  };
  std::size_t max_excluded = 0, db_size = 0;  // db_size: candidates per query (the AR@1% cut-off), the largest
  std::vector<std::vector<std::size_t>> truth(n);
  double chance_sum = 0.0;
  const double r2 = options.eval_distance * options.eval_distance;
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t skipped = 0;
    for (std::size_t j = 0; j < n; ++j) {
      if (excluded(i, j)) {
        ++skipped;
        continue;
      }
      const double dx = entries[i].x - entries[j].x, dy = entries[i].y - entries[j].y;
      if (dx * dx + dy * dy <= r2) truth[i].push_back(j);
    }
    if (!truth[i].empty()) chance_sum += double(truth[i].size()) / double(n - skipped);
    max_excluded = std::max(max_excluded, skipped);
    db_size = std::max(db_size, n - skipped);
  }
  const auto retrieved = evaluation::rankExact(database.data(), n, queries.data(), n, dim, evaluation::kNumNeighbours,
                                               excluded, max_excluded);
  const auto m = evaluation::computeRecall(retrieved, truth, db_size);
  ValidationResult r;
  r.ar1 = m.recall_at_n[0];
  r.ar5 = m.recall_at_n[4];
  r.ar1_percent = m.recall_at_one_percent;
  r.mrr = m.mrr;
  r.num_queries = m.num_queries;
  r.num_evaluated = m.num_evaluated;
  r.chance_ar1 = m.num_evaluated ? 100.0 * chance_sum / double(m.num_evaluated) : 0.0;
  return r;
}

}  // namespace training
}  // namespace pcl_hfl
