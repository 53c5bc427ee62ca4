// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file voxel_downsample.h Voxel downsampling with Open3D's `voxel_down_sample` semantics as a pcl::Filter: the
 *  HOTFormerLoc preprocessing (spec §7) voxelises with Open3D, whose grid differs from pcl::VoxelGrid's. */
#include <pcl/filters/filter.h>
#include <pcl/point_cloud.h>

namespace pcl_hfl {

/** Replaces the points of every occupied voxel by their mean, as Open3D's `PointCloud::VoxelDownSample` does:
 *  the grid starts half a voxel below the minimum of the points (origin = min − leaf/2 per axis, computed in double),
 *  a point falls in voxel floor((p − origin) / leaf), and x, y, z are averaged in double. Other fields (intensity,
 *  colour, normals ...) are averaged as pcl::CentroidPoint averages them. pcl::VoxelGrid instead aligns its grid at
 *  multiples of the leaf size, so the two disagree on which points share a voxel.
 *
 *  Output order: voxels in the order of their first point (Open3D's order is a hash map's, i.e. unspecified).
 *  Points with a non-finite coordinate are skipped and do not move the grid. With setIndices only those points
 *  count, including for the grid origin.
 *
 *  \code
 *  pcl_hfl::VoxelDownsample<pcl::PointXYZ> voxels;
 *  voxels.setLeafSize(0.8);
 *  voxels.setInputCloud(cloud);
 *  voxels.filter(downsampled);
 *  \endcode
 *
 *  Bad input (leaf size <= 0, or a cloud so large for the leaf that voxel indices overflow 32 bits, which Open3D
 *  refuses too): PCL_ERROR and an empty output. */
template <typename PointT>
class VoxelDownsample : public pcl::Filter<PointT> {
  using PointCloud = typename pcl::Filter<PointT>::PointCloud;
  using pcl::Filter<PointT>::filter_name_;
  using pcl::Filter<PointT>::input_;
  using pcl::Filter<PointT>::indices_;

 public:
  using Ptr = pcl::shared_ptr<VoxelDownsample<PointT>>;
  using ConstPtr = pcl::shared_ptr<const VoxelDownsample<PointT>>;

  VoxelDownsample() { filter_name_ = "VoxelDownsample"; }

  /** Edge length of the cubic voxels (m); default 0.8, HOTFormerLoc's. */
  void setLeafSize(double leaf_size) { leaf_size_ = leaf_size; }
  double getLeafSize() const { return leaf_size_; }

 protected:
  void applyFilter(PointCloud& output) override;

 private:
  double leaf_size_ = 0.8;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/voxel_downsample.hpp>
#endif
