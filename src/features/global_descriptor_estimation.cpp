// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/features/impl/global_descriptor_estimation.hpp>

PCL_INSTANTIATE(GlobalDescriptorEstimation, (pcl::PointXYZ)(pcl::PointXYZI))
