#pragma once
/** \file octree_attention_estimation.h Multi-scale local features of HOTFormerLoc's pyramid (the H-OSA outputs that
 *  the global descriptor pools), with each octant's centre in the input frame. */
#include <vector>

#include <pcl/pcl_base.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/features/model_estimator.h>

namespace pcl_hfl {

/** One pyramid level: octant centres and their feature vectors (rows aligned). */
struct OctreeLocalFeatures {
  int depth = 0;
  int channels = 0;
  pcl::PointCloud<pcl::PointXYZ> centres;
  std::vector<float> features;  ///< centres.size() x channels, row-major
};

template <typename PointInT>
class OctreeAttentionEstimation : public pcl::PCLBase<PointInT>, public ModelEstimator {
 public:
  using Ptr = pcl::shared_ptr<OctreeAttentionEstimation<PointInT>>;
  using ConstPtr = pcl::shared_ptr<const OctreeAttentionEstimation<PointInT>>;

  /** Finest level first. On misuse or bad input: PCL_ERROR and an empty output. */
  void compute(std::vector<OctreeLocalFeatures>& output);
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/features/impl/octree_attention_estimation.hpp>
#endif
