// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/training/batch_sampler.h>

#include <algorithm>
#include <sstream>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace training {

BatchSampler::BatchSampler(const datasets::TrainingTuples& tuples, int batch_size, std::uint64_t seed)
    : tuples_(tuples), batch_size_(batch_size), rng_(seed) {
  if (batch_size < 2 || batch_size % 2 != 0)
    throw InvalidInputError("batch size must be even and >= 2, got " + std::to_string(batch_size));
}

std::vector<std::vector<int>> BatchSampler::epoch() {
  const int n = static_cast<int>(tuples_.size());
  std::vector<char> used(static_cast<std::size_t>(n), 0);
  // Unused elements with positives, kept as a swap-remove pool so each pick is O(1).
  std::vector<int> pool;
  for (int i = 0; i < n; ++i)
    if (!tuples_.positives[i].empty()) pool.push_back(i);
  std::vector<int> where(static_cast<std::size_t>(n), -1);
  for (std::size_t k = 0; k < pool.size(); ++k) where[pool[k]] = static_cast<int>(k);
  auto take = [&](int e) {
    used[e] = 1;
    const int k = where[e];
    if (k < 0) return;
    where[pool.back()] = k;
    pool[k] = pool.back();
    pool.pop_back();
    where[e] = -1;
  };
  std::vector<std::vector<int>> batches;
  std::vector<int> current;
  std::vector<int> unused_positives;
  while (!pool.empty()) {
    const int anchor = pool[std::uniform_int_distribution<std::size_t>(0, pool.size() - 1)(rng_)];
    take(anchor);
    const auto& pos = tuples_.positives[anchor];
    unused_positives.clear();
    for (int p : pos)
      if (!used[p]) unused_positives.push_back(p);
    const auto& from = unused_positives.empty() ? pos : unused_positives;
    const int positive = from[std::uniform_int_distribution<std::size_t>(0, from.size() - 1)(rng_)];
    take(positive);
    current.push_back(anchor);
    current.push_back(positive);
    if (static_cast<int>(current.size()) >= batch_size_) {
      batches.push_back(std::move(current));
      current.clear();
    }
  }
  if (current.size() >= 4) batches.push_back(std::move(current));
  return batches;
}

std::string BatchSampler::getState() const {
  std::ostringstream out;
  out << rng_;
  return out.str();
}

void BatchSampler::setState(const std::string& state) {
  std::istringstream in(state);
  in >> rng_;
  if (!in) throw InvalidInputError("invalid batch sampler state");
}

BatchMasks batchMasks(const datasets::TrainingTuples& tuples, const std::vector<int>& batch) {
  BatchMasks m;
  m.size = static_cast<int>(batch.size());
  const std::size_t b = batch.size();
  m.positives.assign(b * b, 0);
  m.negatives.assign(b * b, 0);
  for (std::size_t i = 0; i < b; ++i)
    for (std::size_t j = 0; j < b; ++j) {
      const auto& pos = tuples.positives[batch[i]];
      const auto& nn = tuples.non_negatives[batch[i]];
      m.positives[i * b + j] = std::binary_search(pos.begin(), pos.end(), batch[j]);
      m.negatives[i * b + j] = !std::binary_search(nn.begin(), nn.end(), batch[j]);
    }
  return m;
}

}  // namespace training
}  // namespace pcl_hfl
