#include <pcl/point_types.h>
// PCL's implementation instantiated here, not taken from libpcl_filters: that library and the libpcl_sample_consensus
// it loads cost every process ~9 MB of resident pages and start-up time for these few functions.
#include <pcl/filters/impl/filter_indices.hpp>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/impl/cylindrical_coordinates.hpp>

template class pcl_hfl::CylindricalCoordinates<pcl::PointXYZ>;
template class pcl_hfl::CylindricalCoordinates<pcl::PointXYZI>;
