// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cmath>

#include <pcl/console/print.h>

#include <pcl_hfl/filters/unit_box_normalization.h>

namespace pcl_hfl {

template <typename PointT>
void UnitBoxNormalization<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  if (extract_removed_indices_) removed_indices_->clear();
  pcl::Indices finite;
  finite.reserve(indices_->size());
  for (const auto idx : *indices_) {
    const PointT& p = (*input_)[idx];
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
      finite.push_back(idx);
    else if (extract_removed_indices_)
      removed_indices_->push_back(idx);
  }
  if (finite.empty()) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] No finite point to normalize.\n", filter_name_.c_str());
    transform_ = NormalizationTransform();
    return;
  }
  transform_ = unitBoxTransform(toPointMatrix(*input_, &finite));
  output.reserve(finite.size());
  for (const auto idx : finite) {
    PointT q = (*input_)[idx];
    q.x = transform_.forward(q.x, 0);
    q.y = transform_.forward(q.y, 1);
    q.z = transform_.forward(q.z, 2);
    if (mask_outside_ && !(std::abs(q.x) <= 1.0f && std::abs(q.y) <= 1.0f && std::abs(q.z) <= 1.0f)) {
      if (extract_removed_indices_) removed_indices_->push_back(idx);
      continue;
    }
    output.push_back(q);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = true;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_UnitBoxNormalization(T) template class pcl_hfl::UnitBoxNormalization<T>;
