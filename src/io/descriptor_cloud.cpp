// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/descriptor_cloud.h>

#include <cstring>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

pcl::PointCloud<GlobalDescriptorSignature256> toPointCloud(const DescriptorSet& set) {
  set.validate();
  if (set.descriptor_size != GlobalDescriptorSignature256::descriptorSize())
    throw InvalidInputError("descriptor dimension " + std::to_string(set.descriptor_size) + " is not " +
                            std::to_string(GlobalDescriptorSignature256::descriptorSize()));
  pcl::PointCloud<GlobalDescriptorSignature256> cloud;
  cloud.resize(set.size());
  for (std::size_t i = 0; i < set.size(); ++i)
    std::memcpy(cloud[i].descriptor, set.row(i), sizeof(cloud[i].descriptor));
  return cloud;
}

DescriptorSet fromPointCloud(const pcl::PointCloud<GlobalDescriptorSignature256>& cloud,
                             const std::vector<std::string>& names, const ModelIdentity& model) {
  if (names.size() != cloud.size())
    throw InvalidInputError(std::to_string(names.size()) + " names for " + std::to_string(cloud.size()) + " descriptors");
  DescriptorSet set;
  set.descriptor_size = GlobalDescriptorSignature256::descriptorSize();
  set.model = model;
  for (std::size_t i = 0; i < cloud.size(); ++i) set.append(names[i], cloud[i].descriptor);
  return set;
}

}  // namespace io
}  // namespace pcl_hfl
