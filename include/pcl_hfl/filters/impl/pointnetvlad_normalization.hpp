// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cmath>

#include <pcl/common/point_tests.h>
#include <pcl/console/print.h>

#include <pcl_hfl/filters/pointnetvlad_normalization.h>

namespace pcl_hfl {

template <typename PointT>
void PointNetVladNormalization<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  output.is_dense = true;
  if (extract_removed_indices_) removed_indices_->clear();
  centroid_.setZero();
  scale_ = 1.0;
  const auto xyz = [](const PointT& p) { return Eigen::Vector3d(p.x, p.y, p.z); };
  std::size_t n = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto i : *indices_)
    if (pcl::isXYZFinite((*input_)[i])) {
      sum += xyz((*input_)[i]);
      ++n;
    }
  if (n == 0) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] No finite point selected.\n", filter_name_.c_str());
    return;
  }
  const Eigen::Vector3d centroid = sum / static_cast<double>(n);
  double distance = 0.0;
  for (const auto i : *indices_)
    if (pcl::isXYZFinite((*input_)[i])) distance += (xyz((*input_)[i]) - centroid).norm();
  distance /= static_cast<double>(n);
  if (!(distance > 0.0)) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] All points coincide: no scale.\n", filter_name_.c_str());
    return;
  }
  centroid_ = centroid;
  scale_ = 0.5 / distance;
  output.reserve(n);
  for (const auto i : *indices_) {
    const PointT& p = (*input_)[i];
    const Eigen::Vector3d q = scale_ * (xyz(p) - centroid_);
    if (!pcl::isXYZFinite(p) || q.cwiseAbs().maxCoeff() > 1.0) {
      if (extract_removed_indices_) removed_indices_->push_back(i);
      continue;
    }
    PointT out = p;
    out.x = static_cast<float>(q.x());
    out.y = static_cast<float>(q.y());
    out.z = static_cast<float>(q.z());
    output.push_back(out);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_PointNetVladNormalization(T) template class pcl_hfl::PointNetVladNormalization<T>;
