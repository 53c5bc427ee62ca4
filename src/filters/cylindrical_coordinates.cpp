// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>
// Instantiated from PCL's impl header instead of linked from libpcl_filters (docs/architecture.md, "Start-up cost").
#include <pcl/filters/impl/filter_indices.hpp>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/impl/cylindrical_coordinates.hpp>

PCL_INSTANTIATE(CylindricalCoordinates, (pcl::PointXYZ)(pcl::PointXYZI))
