// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/features/impl/octree_attention_estimation.hpp>
#include <pcl_hfl/features/octree_attention_estimation.h>

PCL_INSTANTIATE(OctreeAttentionEstimation, (pcl::PointXYZ)(pcl::PointXYZI))
