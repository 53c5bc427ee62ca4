// SPDX-License-Identifier: BSD-3-Clause
#include "training/cloud_store.h"

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/pcd_reader.h>

namespace pcl_hfl {
namespace training {

CloudStore::CloudStore(std::vector<datasets::ManifestEntry> entries, const PreprocessingOptions& sensor_frame,
                       std::size_t& budget)
    : entries_(std::move(entries)), sensor_frame_(sensor_frame), cached_(entries_.size()) {
  for (std::size_t i = 0; i < entries_.size(); ++i) {
    auto c = load(i);
    const std::size_t bytes = static_cast<std::size_t>(c.size()) * sizeof(float);
    if (bytes > budget) continue;
    budget -= bytes;
    cached_[i] = std::move(c);
    ++num_cached_;
  }
}

const PointMatrix& CloudStore::get(std::size_t i, PointMatrix& scratch) const {
  if (cached_[i].rows() > 0) return cached_[i];
  scratch = load(i);
  return scratch;
}

PointMatrix CloudStore::load(std::size_t i) const {
  auto c = io::loadPointsPCD(entries_[i].file).points;
  // In the sensor frame, before augmentation, as inference does them.
  cropHorizontal(c, sensor_frame_.crop_radius);
  if (c.rows() == 0)
    throw InvalidInputError("cloud '" + entries_[i].file + "' has no finite point (within the crop radius)");
  cropHeightBand(c, sensor_frame_.height_band);
  alignYaw(c, sensor_frame_.yaw_alignment);
  return c;
}

}  // namespace training
}  // namespace pcl_hfl
