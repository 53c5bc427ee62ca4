#pragma once
/** \file point_types.h The registered point type that carries one HOTFormerLoc global descriptor. */
#include <ostream>

#include <pcl/point_representation.h>
#include <pcl/point_types.h>
#include <pcl/register_point_struct.h>

namespace pcl_hfl {

/** One 256-d L2-normalised global descriptor, as a PCL signature point (like pcl::VFHSignature308): a cloud of one
 *  such point describes one submap. Registered for PCD I/O under the field name "descriptor" (COUNT 256). */
struct GlobalDescriptorSignature256 {
  float descriptor[256];
  static constexpr int descriptorSize() { return 256; }

  GlobalDescriptorSignature256() {
    for (float& v : descriptor) v = 0.0f;
  }
  friend std::ostream& operator<<(std::ostream& os, const GlobalDescriptorSignature256& p);
};

}  // namespace pcl_hfl

POINT_CLOUD_REGISTER_POINT_STRUCT(pcl_hfl::GlobalDescriptorSignature256, (float[256], descriptor, descriptor))

namespace pcl {
/** All 256 values take part in distances: PCL's generic representation would use only the first 3, so
 *  KdTreeFLANN would silently compare 3 of the 256 dimensions. */
template <>
class DefaultPointRepresentation<pcl_hfl::GlobalDescriptorSignature256>
    : public DefaultFeatureRepresentation<pcl_hfl::GlobalDescriptorSignature256> {};
}  // namespace pcl

// pcl::KdTreeFLANN and pcl::search::KdTree (what pcl::registration and pcl::Feature use) are instantiated for the
// signature in the core library (src/point_types.cpp), so users need not include PCL's impl headers.
