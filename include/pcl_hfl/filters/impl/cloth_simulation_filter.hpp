// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cmath>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/cloth_simulation_filter.h>

namespace pcl_hfl {

template <typename PointT>
bool ClothSimulationFilter<PointT>::computeLabels() {
  labels_.assign(indices_->size(), kInvalid);
  xyz_.resize(3 * indices_->size());
  std::size_t n = 0;
  for (std::size_t pos = 0; pos < indices_->size(); ++pos) {
    const PointT& p = (*input_)[(*indices_)[pos]];
    if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))) continue;
    labels_[pos] = kOffGround;  // finite: classified below
    xyz_[3 * n] = p.x;
    xyz_[3 * n + 1] = p.y;
    xyz_[3 * n + 2] = p.z;
    ++n;
  }
  stats_ = ClothSimulationStats();
  if (n == 0) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] No finite point selected.\n", filter_name_.c_str());
    labels_.clear();
    return false;
  }
  finite_labels_.resize(n);
  try {
    sim_.setOptions(params_);
    sim_.classify(xyz_.data(), n, finite_labels_.data(), &stats_);
  } catch (const InvalidInputError& e) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] %s\n", filter_name_.c_str(), e.what());
    labels_.clear();
    return false;
  }
  std::size_t next = 0;
  for (auto& label : labels_)
    if (label != kInvalid) label = finite_labels_[next++];
  return true;
}

template <typename PointT>
void ClothSimulationFilter<PointT>::classify(std::vector<std::uint8_t>& labels) {
  labels.clear();
  if (!this->initCompute()) return;
  if (computeLabels()) labels = labels_;
  this->deinitCompute();
}

template <typename PointT>
void ClothSimulationFilter<PointT>::applyFilter(pcl::Indices& indices) {
  indices.clear();
  if (extract_removed_indices_) removed_indices_->clear();
  if (!computeLabels()) return;
  const std::uint8_t keep = negative_ ? kGround : kOffGround;
  indices.reserve(indices_->size());
  for (std::size_t pos = 0; pos < indices_->size(); ++pos) {
    if (labels_[pos] == keep)
      indices.push_back((*indices_)[pos]);
    else if (extract_removed_indices_)
      removed_indices_->push_back((*indices_)[pos]);
  }
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_ClothSimulationFilter(T) template class pcl_hfl::ClothSimulationFilter<T>;
