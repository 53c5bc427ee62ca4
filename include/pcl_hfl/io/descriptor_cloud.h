// SPDX-License-Identifier: BSD-3-Clause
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

/** The descriptors of a cloud (e.g. GlobalDescriptorEstimation's output) as a named set of a model, ready for
 *  writeDescriptorFile: `writeDescriptorFile("a.desc.pcd", fromPointCloud(out, {"a"}, identity),
 *  DescriptorFileFormat::kPcd)` writes a PCD that PCL reads and that carries the metadata the tools need.
 *  \throws InvalidInputError unless there is one name per point. */
DescriptorSet fromPointCloud(const pcl::PointCloud<GlobalDescriptorSignature256>& cloud,
                             const std::vector<std::string>& names, const ModelIdentity& model);

}  // namespace io
}  // namespace pcl_hfl
