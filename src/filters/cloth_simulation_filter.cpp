// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>
// Instantiated from PCL's impl header instead of linked from libpcl_filters (docs/architecture.md, "Start-up cost").
#include <pcl/filters/impl/filter_indices.hpp>

#include <pcl_hfl/filters/cloth_simulation_filter.h>
#include <pcl_hfl/filters/impl/cloth_simulation_filter.hpp>

PCL_INSTANTIATE(ClothSimulationFilter, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
