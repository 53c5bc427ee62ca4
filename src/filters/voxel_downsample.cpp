// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/impl/voxel_downsample.hpp>

PCL_INSTANTIATE(VoxelDownsample, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
