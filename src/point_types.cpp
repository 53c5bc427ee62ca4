// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/point_types.h>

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

template class pcl::KdTreeFLANN<pcl_hfl::GlobalDescriptorSignature256>;
template class pcl::search::Search<pcl_hfl::GlobalDescriptorSignature256>;
template class pcl::search::KdTree<pcl_hfl::GlobalDescriptorSignature256>;
