// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cstdint>
#include <vector>

#include <pcl/common/centroid.h>
#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/voxel_downsample.h>
#include <pcl_hfl/filters/voxel_downsample_core.h>

namespace pcl_hfl {

template <typename PointT>
void VoxelDownsample<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  output.is_dense = true;
  // Every selected point, non-finite ones included: the core skips those and says where each other point went.
  PointMatrix xyz(static_cast<Eigen::Index>(indices_->size()), 3);
  for (std::size_t pos = 0; pos < indices_->size(); ++pos) {
    const PointT& p = (*input_)[(*indices_)[pos]];
    xyz.row(static_cast<Eigen::Index>(pos)) << p.x, p.y, p.z;
  }
  std::vector<std::int64_t> voxel_of;
  PointMatrix means;
  try {
    means = voxelDownsample(xyz, leaf_size_, &voxel_of);
  } catch (const InvalidInputError& e) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] %s\n", filter_name_.c_str(), e.what());
    return;
  }
  std::vector<pcl::CentroidPoint<PointT>> fields(static_cast<std::size_t>(means.rows()));
  for (std::size_t pos = 0; pos < voxel_of.size(); ++pos)
    if (voxel_of[pos] >= 0) fields[static_cast<std::size_t>(voxel_of[pos])].add((*input_)[(*indices_)[pos]]);
  output.resize(fields.size());
  for (std::size_t k = 0; k < fields.size(); ++k) {
    PointT& out = output[k];
    fields[k].get(out);
    const auto row = static_cast<Eigen::Index>(k);
    out.x = means(row, 0);
    out.y = means(row, 1);
    out.z = means(row, 2);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_VoxelDownsample(T) template class pcl_hfl::VoxelDownsample<T>;
