// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file voxel_downsample.h Voxel downsampling with Open3D's `voxel_down_sample` semantics as a pcl::Filter, the thin
 *  PCL adapter of voxelDownsample (voxel_downsample_core.h), which holds the algorithm: the HOTFormerLoc
 *  preprocessing (spec §7) voxelises with Open3D, whose grid differs from pcl::VoxelGrid's. */
#include <pcl/filters/filter.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/filters/voxel_downsample_core.h>

namespace pcl_hfl {

/** Replaces the points of every occupied voxel by their mean, as Open3D's `PointCloud::VoxelDownSample` does
 *  (voxelDownsample() gives the grid, the order and the precision). Other fields (intensity, colour, normals ...)
 *  are averaged as pcl::CentroidPoint averages them. Points with a non-finite coordinate are skipped and do not move
 *  the grid. With setIndices only those points count, including for the grid origin.
 *
 *  \code
 *  pcl_hfl::VoxelDownsample<pcl::PointXYZ> voxels;
 *  voxels.setLeafSize(0.8);
 *  voxels.setInputCloud(cloud);
 *  voxels.filter(downsampled);
 *  \endcode
 *
 *  Bad input (leaf size <= 0, or a cloud so large for the leaf that voxel indices overflow 32 bits, which Open3D
 *  refuses too): PCL_ERROR and an empty output, as PCL's filters do; voxelDownsample() throws instead. */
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
