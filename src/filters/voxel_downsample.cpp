// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/impl/voxel_downsample.hpp>

#define PCL_INSTANTIATE_VoxelDownsample(T) template class pcl_hfl::VoxelDownsample<T>;
PCL_INSTANTIATE(VoxelDownsample, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
