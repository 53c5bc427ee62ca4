// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file point_types.h The registered point types of HOTFormerLoc's outputs: a global descriptor, and a local
 *  feature of the attention pyramid at its octant's centre. */
#include <ostream>

#include <pcl/point_representation.h>
#include <pcl/point_types.h>
#include <pcl/register_point_struct.h>

namespace pcl_hfl {

/** One 256-d L2-normalized global descriptor, as a PCL signature point (like pcl::VFHSignature308): a cloud of one
 *  such point describes one submap. Registered for PCD I/O under the field name "descriptor" (COUNT 256). */
struct GlobalDescriptorSignature256 {
  float descriptor[256];
  static constexpr int descriptorSize() { return 256; }

  GlobalDescriptorSignature256() {
    for (float& v : descriptor) v = 0.0f;
  }
  friend std::ostream& operator<<(std::ostream& os, const GlobalDescriptorSignature256& p);
};

/** One local feature of the attention pyramid (an H-OSA output, what the global descriptor pools) at its octant's
 *  centre in the input frame, with the octree depth of its pyramid level: a cloud of these goes into PCD files and
 *  spatial kd-trees (x, y, z) like any PCL feature cloud. 256 channels, the pyramid width of the released models. */
struct EIGEN_ALIGN16 OctreeLocalFeature256 {
  PCL_ADD_POINT4D;
  float feature[256];
  int depth;
  static constexpr int descriptorSize() { return 256; }

  OctreeLocalFeature256() : depth(0) {
    x = y = z = 0.0f;
    data[3] = 1.0f;
    for (float& v : feature) v = 0.0f;
  }
  PCL_MAKE_ALIGNED_OPERATOR_NEW
};

}  // namespace pcl_hfl

POINT_CLOUD_REGISTER_POINT_STRUCT(pcl_hfl::GlobalDescriptorSignature256, (float[256], descriptor, descriptor))
POINT_CLOUD_REGISTER_POINT_STRUCT(pcl_hfl::OctreeLocalFeature256,
                                  (float, x, x)(float, y, y)(float, z, z)(float[256], feature, feature)(int, depth, depth))

namespace pcl {
/** All 256 values take part in distances: PCL's generic representation would use only the first 3, so
 *  KdTreeFLANN would silently compare 3 of the 256 dimensions. */
template <>
class DefaultPointRepresentation<pcl_hfl::GlobalDescriptorSignature256>
    : public DefaultFeatureRepresentation<pcl_hfl::GlobalDescriptorSignature256> {};
}  // namespace pcl

// pcl::KdTreeFLANN and pcl::search::KdTree (what pcl::registration and pcl::Feature use) are instantiated for the
// signature in the core library (src/point_types.cpp), so users need not include PCL's impl headers.
