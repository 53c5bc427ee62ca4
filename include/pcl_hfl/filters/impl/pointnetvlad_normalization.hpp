// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cstdint>
#include <vector>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/pointnetvlad_normalization.h>
#include <pcl_hfl/filters/pointnetvlad_normalization_core.h>

namespace pcl_hfl {

template <typename PointT>
void PointNetVladNormalization<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  output.is_dense = true;
  if (extract_removed_indices_) removed_indices_->clear();
  centroid_.setZero();
  scale_ = 1.0;
  // Every selected point, non-finite ones included: the core skips those and names the rows it keeps.
  PointMatrix xyz(static_cast<Eigen::Index>(indices_->size()), 3);
  for (std::size_t pos = 0; pos < indices_->size(); ++pos) {
    const PointT& p = (*input_)[(*indices_)[pos]];
    xyz.row(static_cast<Eigen::Index>(pos)) << p.x, p.y, p.z;
  }
  PointNetVladTransform transform;
  std::vector<Eigen::Index> kept;
  PointMatrix normalized;
  try {
    normalized = normalizePointNetVlad(xyz, &transform, &kept);
  } catch (const InvalidInputError& e) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] %s\n", filter_name_.c_str(), e.what());
    return;
  }
  centroid_ = transform.centroid;
  scale_ = transform.scale;
  output.resize(kept.size());
  std::size_t next = 0;  // kept rows are ascending: one pass sorts every selected point into kept or removed
  for (std::size_t pos = 0; pos < indices_->size(); ++pos) {
    const auto index = (*indices_)[pos];
    if (next < kept.size() && kept[next] == static_cast<Eigen::Index>(pos)) {
      PointT& out = output[next];
      out = (*input_)[index];
      const auto row = static_cast<Eigen::Index>(next++);
      out.x = normalized(row, 0);
      out.y = normalized(row, 1);
      out.z = normalized(row, 2);
    } else if (extract_removed_indices_) {
      removed_indices_->push_back(index);
    }
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_PointNetVladNormalization(T) template class pcl_hfl::PointNetVladNormalization<T>;
