// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The trainer's clouds: each read and checked once when training starts, kept in memory while they fit the budget.
#include <cstddef>
#include <vector>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace training {

/** The clouds of a manifest split, cropped and yaw-aligned as the model's preprocessing asks, each read and checked once up front; kept in memory while they fit
 *  the byte budget (shared by the splits, first come first kept), read from disk again at every use otherwise. */
class CloudStore {
 public:
  /** \throws IOError / FormatError (unreadable cloud), InvalidInputError (no point within the crop radius). */
  CloudStore(std::vector<datasets::ManifestEntry> entries, const PreprocessingOptions& sensor_frame,
             std::size_t& budget);

  std::size_t size() const { return entries_.size(); }
  std::size_t numCached() const { return num_cached_; }
  const std::vector<datasets::ManifestEntry>& entries() const { return entries_; }

  /** Cloud i: the kept copy, or read into \p scratch. (Every loaded cloud has points, so an empty slot is one
   *  that was not kept.) */
  const PointMatrix& get(std::size_t i, PointMatrix& scratch) const;

 private:
  PointMatrix load(std::size_t i) const;

  std::vector<datasets::ManifestEntry> entries_;
  PreprocessingOptions sensor_frame_;  ///< its crop_radius and yaw_alignment are applied at load
  std::vector<PointMatrix> cached_;
  std::size_t num_cached_ = 0;
};

}  // namespace training
}  // namespace pcl_hfl
