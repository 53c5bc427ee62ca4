#include "training/validation_ranking.h"

#include <algorithm>
#include <utility>

#include <ATen/ATen.h>

#include <pcl_hfl/evaluation/place_recognition_metrics.h>
#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace training {

ValidationResult rankValidation(const std::vector<float>& queries, const std::vector<float>& database, int dim,
                                const std::vector<ManifestEntry>& entries, const ValidationRankingOptions& options) {
  const std::size_t n = entries.size();
  if (dim <= 0 || queries.size() != n * dim || database.size() != n * dim)
    throw InvalidInputError("validation ranking: descriptors do not match the " + std::to_string(n) + " entries");
  if (options.query_block < 1) throw InvalidInputError("validation ranking: query block must be >= 1");
  const auto db = at::from_blob(const_cast<float*>(database.data()), {static_cast<long>(n), dim}, at::kFloat);
  const auto q = at::from_blob(const_cast<float*>(queries.data()), {static_cast<long>(n), dim}, at::kFloat);
  std::vector<std::vector<std::size_t>> retrieved(n), truth(n);
  std::size_t db_size = 0;  // candidates per query (the AR@1% cut-off); the largest when runs are skipped
  const double r2 = options.eval_distance * options.eval_distance;
  const std::size_t block = options.query_block;
  at::Tensor dist;
  for (std::size_t i = 0; i < n; ++i) {
    if (i % block == 0)
      dist = at::cdist(q.narrow(0, static_cast<long>(i), static_cast<long>(std::min(block, n - i))), db).contiguous();
    const float* dp = dist.data_ptr<float>() + (i % block) * n;  // this query's distances
    // Candidates: every other validation cloud (optionally of another run); database rows re-indexed densely.
    std::vector<std::pair<float, std::size_t>> cand;
    std::size_t row = 0;
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i || (options.skip_same_run && entries[j].run == entries[i].run)) continue;
      cand.push_back({dp[j], row});
      const double dx = entries[i].x - entries[j].x, dy = entries[i].y - entries[j].y;
      if (dx * dx + dy * dy <= r2) truth[i].push_back(row);
      ++row;
    }
    db_size = std::max(db_size, cand.size());
    const std::size_t k = std::min<std::size_t>(evaluation::kNumNeighbours, cand.size());
    std::partial_sort(cand.begin(), cand.begin() + k, cand.end());
    for (std::size_t t = 0; t < k; ++t) retrieved[i].push_back(cand[t].second);
  }
  const auto m = evaluation::computeRecall(retrieved, truth, db_size);
  ValidationResult r;
  r.ar1 = m.recall_at_n[0];
  r.ar5 = m.recall_at_n[4];
  r.ar1_percent = m.recall_at_one_percent;
  r.mrr = m.mrr;
  r.num_queries = m.num_queries;
  r.num_evaluated = m.num_evaluated;
  return r;
}

}  // namespace training
}  // namespace pcl_hfl
