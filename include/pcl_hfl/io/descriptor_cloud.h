#pragma once
/** \file descriptor_cloud.h Descriptor sets as PCL clouds of GlobalDescriptorSignature256 (one point per
 *  descriptor): the PCL edge of the descriptor files, for kd-trees and plain pcl::io PCD files. */
#include <pcl/point_cloud.h>

#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/point_types.h>

namespace pcl_hfl {
namespace io {

/** One point per descriptor. \throws InvalidInputError unless the descriptor size is 256. */
pcl::PointCloud<GlobalDescriptorSignature256> toPointCloud(const DescriptorSet& set);

}  // namespace io
}  // namespace pcl_hfl
