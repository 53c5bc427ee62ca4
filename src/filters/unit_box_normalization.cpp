// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/impl/unit_box_normalization.hpp>
#include <pcl_hfl/filters/unit_box_normalization.h>

PCL_INSTANTIATE(UnitBoxNormalization, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
