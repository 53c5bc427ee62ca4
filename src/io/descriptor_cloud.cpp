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

}  // namespace io
}  // namespace pcl_hfl
