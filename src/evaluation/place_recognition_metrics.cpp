// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/evaluation/place_recognition_metrics.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace evaluation {

long long pythonRound(double x) {
  const double f = std::floor(x);
  const double diff = x - f;
  if (diff > 0.5) return static_cast<long long>(f) + 1;
  if (diff < 0.5) return static_cast<long long>(f);
  const auto fi = static_cast<long long>(f);
  return fi % 2 == 0 ? fi : fi + 1;
}

std::size_t onePercentThreshold(std::size_t database_size) {
  return static_cast<std::size_t>(std::max(pythonRound(static_cast<double>(database_size) / 100.0), 1LL));
}

RecallMetrics computeRecall(const std::vector<std::vector<std::size_t>>& retrieved,
                            const std::vector<std::vector<std::size_t>>& true_neighbours, std::size_t database_size,
                            std::vector<int>* first_true_rank) {
  if (retrieved.size() != true_neighbours.size())
    throw InvalidInputError("computeRecall: " + std::to_string(retrieved.size()) + " result lists for " +
                            std::to_string(true_neighbours.size()) + " queries");
  const std::size_t one_percent = std::min<std::size_t>(onePercentThreshold(database_size), kNumNeighbours);
  std::vector<double> first_hit(kNumNeighbours, 0.0);
  std::size_t evaluated = 0, one_percent_hits = 0;
  double reciprocal_sum = 0.0;
  std::size_t hits = 0;
  if (first_true_rank) first_true_rank->assign(retrieved.size(), 0);
  for (std::size_t q = 0; q < retrieved.size(); ++q) {
    if (true_neighbours[q].empty()) continue;
    ++evaluated;
    const std::unordered_set<std::size_t> truth(true_neighbours[q].begin(), true_neighbours[q].end());
    const std::size_t n = std::min<std::size_t>(retrieved[q].size(), kNumNeighbours);
    for (std::size_t j = 0; j < n; ++j)
      if (truth.count(retrieved[q][j])) {
        first_hit[j] += 1.0;
        reciprocal_sum += 1.0 / static_cast<double>(j + 1);
        ++hits;
        if (j < one_percent) ++one_percent_hits;
        if (first_true_rank) (*first_true_rank)[q] = static_cast<int>(j + 1);
        break;
      }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  RecallMetrics m;
  m.num_queries = retrieved.size();
  m.num_evaluated = evaluated;
  m.recall_at_n.resize(kNumNeighbours);
  double cumulative = 0.0;
  for (int j = 0; j < kNumNeighbours; ++j) {
    cumulative += first_hit[j];
    m.recall_at_n[j] = evaluated ? cumulative / static_cast<double>(evaluated) * 100.0 : nan;
  }
  m.recall_at_one_percent = evaluated ? static_cast<double>(one_percent_hits) / evaluated * 100.0 : nan;
  m.mrr = hits ? reciprocal_sum / static_cast<double>(hits) * 100.0 : nan;
  return m;
}

RecallMetrics meanMetrics(const std::vector<RecallMetrics>& parts) {
  RecallMetrics m;
  m.recall_at_n.assign(kNumNeighbours, 0.0);
  std::size_t averaged = 0, with_mrr = 0;
  for (const auto& p : parts) {
    m.num_queries += p.num_queries;
    m.num_evaluated += p.num_evaluated;
    if (p.num_evaluated == 0) continue;  // its figures are 0/0 (nan): left out, not spread
    ++averaged;
    for (int j = 0; j < kNumNeighbours; ++j) m.recall_at_n[j] += p.recall_at_n.at(j);
    m.recall_at_one_percent += p.recall_at_one_percent;
    if (!std::isnan(p.mrr)) m.mrr += p.mrr, ++with_mrr;
  }
  if (averaged == 0) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::fill(m.recall_at_n.begin(), m.recall_at_n.end(), nan);
    m.recall_at_one_percent = m.mrr = nan;
    return m;
  }
  const double n = static_cast<double>(averaged);
  for (auto& v : m.recall_at_n) v /= n;
  m.recall_at_one_percent /= n;
  m.mrr = with_mrr ? m.mrr / static_cast<double>(with_mrr) : std::numeric_limits<double>::quiet_NaN();
  return m;
}

}  // namespace evaluation
}  // namespace pcl_hfl
