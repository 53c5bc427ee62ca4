// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations for the common point types (PCL_INSTANTIATE style): users need not include impl/.
#include <pcl/point_types.h>

#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/features/impl/global_descriptor_estimation.hpp>
#include <pcl_hfl/features/impl/octree_attention_estimation.hpp>
#include <pcl_hfl/features/octree_attention_estimation.h>

namespace pcl_hfl {
template class GlobalDescriptorEstimation<pcl::PointXYZ>;
template class GlobalDescriptorEstimation<pcl::PointXYZI>;
template class OctreeAttentionEstimation<pcl::PointXYZ>;
template class OctreeAttentionEstimation<pcl::PointXYZI>;
}  // namespace pcl_hfl
