#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>
// PCL's implementation instantiated here, not taken from libpcl_filters: that library and the libpcl_sample_consensus
// it loads cost every process ~9 MB of resident pages and start-up time for these few functions.
#include <pcl/filters/impl/filter_indices.hpp>

#include <pcl_hfl/filters/cloth_simulation_filter.h>
#include <pcl_hfl/filters/impl/cloth_simulation_filter.hpp>

#define PCL_INSTANTIATE_ClothSimulationFilter(T) template class pcl_hfl::ClothSimulationFilter<T>;
PCL_INSTANTIATE(ClothSimulationFilter, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
