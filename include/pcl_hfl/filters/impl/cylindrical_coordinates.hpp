// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cmath>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/preprocessing.h>

namespace pcl_hfl {

template <typename PointT>
bool CylindricalCoordinates<PointT>::keep(const PointT& p) const {
  if (inverse_ || !mask_outside_) return true;
  return std::abs(p.x) <= 1.0f && std::abs(p.y) <= 1.0f && std::abs(p.z) <= 1.0f &&
         std::sqrt(p.x * p.x + p.y * p.y) <= 1.0f;
}

template <typename PointT>
void CylindricalCoordinates<PointT>::applyFilter(pcl::Indices& indices) {
  indices.clear();
  if (extract_removed_indices_) removed_indices_->clear();
  for (const auto idx : *indices_) {
    if (keep((*input_)[idx]) != negative_)
      indices.push_back(idx);
    else if (extract_removed_indices_)
      removed_indices_->push_back(idx);
  }
}

template <typename PointT>
void CylindricalCoordinates<PointT>::applyFilter(PointCloud& output) {
  pcl::Indices kept;
  applyFilter(kept);
  output.clear();
  output.reserve(kept.size());
  for (const auto idx : kept) {
    PointT q = (*input_)[idx];
    if (!negative_) {  // the removed points are returned as they were
      const float in[3] = {q.x, q.y, q.z};
      float out[3];
      if (inverse_)
        cylindricalToCartesian(in, out);
      else
        cartesianToCylindrical(in, out);
      q.x = out[0];
      q.y = out[1];
      q.z = out[2];
    }
    output.push_back(q);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = input_->is_dense;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_CylindricalCoordinates(T) template class pcl_hfl::CylindricalCoordinates<T>;
