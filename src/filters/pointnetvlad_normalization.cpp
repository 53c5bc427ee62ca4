// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/impl/pointnetvlad_normalization.hpp>

PCL_INSTANTIATE(PointNetVladNormalization, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
