#include <pcl/point_types.h>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/impl/cylindrical_coordinates.hpp>

template class pcl_hfl::CylindricalCoordinates<pcl::PointXYZ>;
template class pcl_hfl::CylindricalCoordinates<pcl::PointXYZI>;
