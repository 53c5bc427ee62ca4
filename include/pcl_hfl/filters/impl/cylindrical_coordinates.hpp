#pragma once
#include <cmath>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/preprocessing.h>

namespace pcl_hfl {

template <typename PointT>
void CylindricalCoordinates<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  output.reserve(indices_->size());
  if (extract_removed_indices_) removed_indices_->clear();
  for (const auto idx : *indices_) {
    const PointT& p = (*input_)[idx];
    const float in[3] = {p.x, p.y, p.z};
    if (!inverse_ && mask_outside_ &&
        !(std::abs(in[0]) <= 1.0f && std::abs(in[1]) <= 1.0f && std::abs(in[2]) <= 1.0f &&
          std::sqrt(in[0] * in[0] + in[1] * in[1]) <= 1.0f)) {
      if (extract_removed_indices_) removed_indices_->push_back(idx);
      continue;
    }
    float out[3];
    if (inverse_)
      cylindricalToCartesian(in, out);
    else
      cartesianToCylindrical(in, out);
    PointT q = p;
    q.x = out[0];
    q.y = out[1];
    q.z = out[2];
    output.push_back(q);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = input_->is_dense;
}

}  // namespace pcl_hfl
