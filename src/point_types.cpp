// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/point_types.h>

#include <pcl/impl/instantiate.hpp>
#include <pcl/kdtree/impl/kdtree_flann.hpp>
#include <pcl/search/impl/kdtree.hpp>
#include <pcl/search/impl/search.hpp>

namespace pcl_hfl {

std::ostream& operator<<(std::ostream& os, const GlobalDescriptorSignature256& p) {
  os << "(";
  for (int i = 0; i < GlobalDescriptorSignature256::descriptorSize(); ++i) os << (i ? ", " : "") << p.descriptor[i];
  return os << ")";
}

}  // namespace pcl_hfl

// PCL's own instantiation macros (impl/kdtree_flann.hpp, search/impl/*.hpp): without them a kd-tree over the
// signature type does not link.
PCL_INSTANTIATE(KdTreeFLANN, (pcl_hfl::GlobalDescriptorSignature256))
PCL_INSTANTIATE(Search, (pcl_hfl::GlobalDescriptorSignature256))
PCL_INSTANTIATE(KdTree, (pcl_hfl::GlobalDescriptorSignature256))
