// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file batch_sampler.h The official batch sampler (spec §5.1, `HFL: datasets/samplers.py::BatchSampler`): batches
 *  of (anchor, positive) pairs, each element used at most once per epoch where possible. */
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <pcl_hfl/datasets/dataset_manifest.h>

namespace pcl_hfl {
namespace training {

class BatchSampler {
 public:
  using Ptr = std::shared_ptr<BatchSampler>;

  /** \param batch_size elements per batch (even; pairs = batch_size / 2). \throws InvalidInputError if < 2 or odd. */
  BatchSampler(const datasets::TrainingTuples& tuples, int batch_size, std::uint64_t seed);

  /** The batches of one epoch: repeatedly a random unused element, then a random unused positive of it (any
   *  positive if none is unused). Elements without positives never appear. A final partial batch is kept if it
   *  holds at least 4 elements. Consecutive calls give different epochs of the same seeded stream. */
  std::vector<std::vector<int>> epoch();

  int getBatchSize() const { return batch_size_; }
  /** The random stream's state as text, for checkpoints; setState restores it. \throws InvalidInputError. */
  std::string getState() const;
  void setState(const std::string& state);

 private:
  const datasets::TrainingTuples& tuples_;
  int batch_size_;
  std::mt19937_64 rng_;
};

/** Loss masks of one batch, row-major B x B: positives (j is a positive of i) and negatives (j is not a
 *  non-negative of i). */
struct BatchMasks {
  int size = 0;
  std::vector<std::uint8_t> positives, negatives;
};
BatchMasks batchMasks(const datasets::TrainingTuples& tuples, const std::vector<int>& batch);

}  // namespace training
}  // namespace pcl_hfl
