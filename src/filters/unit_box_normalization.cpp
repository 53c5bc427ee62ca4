// SPDX-License-Identifier: BSD-3-Clause
#include <pcl/point_types.h>

#include <pcl_hfl/filters/impl/unit_box_normalization.hpp>
#include <pcl_hfl/filters/unit_box_normalization.h>

template class pcl_hfl::UnitBoxNormalization<pcl::PointXYZ>;
template class pcl_hfl::UnitBoxNormalization<pcl::PointXYZI>;
template class pcl_hfl::UnitBoxNormalization<pcl::PointXYZRGB>;
