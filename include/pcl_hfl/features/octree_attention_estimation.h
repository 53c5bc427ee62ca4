// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file octree_attention_estimation.h Multi-scale local features of HOTFormerLoc's pyramid (the H-OSA outputs that
 *  the global descriptor pools), with each octant's centre in the input frame. */
#include <vector>

#include <pcl/pcl_base.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/features/model_estimator.h>
#include <pcl_hfl/point_types.h>

namespace pcl_hfl {

/** One pyramid level: octant centres and their feature vectors (rows aligned). */
struct OctreeLocalFeatures {
  int depth = 0;
  int channels = 0;
  pcl::PointCloud<pcl::PointXYZ> centres;
  std::vector<float> features;  ///< centres.size() x channels, row-major
};

/** Usage:
 *  \code
 *  pcl_hfl::OctreeAttentionEstimation<pcl::PointXYZ> est;
 *  est.setModel(model);
 *  est.setInputCloud(cloud);
 *  pcl::PointCloud<pcl_hfl::OctreeLocalFeature256> features;  // every level, finest first, `depth` per point
 *  est.compute(features);
 *  \endcode
 *  As GlobalDescriptorEstimation: initCompute() checks the model, the input and the indices; the output carries the
 *  input's header; misuse gives PCL_ERROR and an empty output. */
template <typename PointInT, typename PointOutT = OctreeLocalFeature256>
class OctreeAttentionEstimation : public pcl::PCLBase<PointInT>, public ModelEstimator {
 public:
  using Ptr = pcl::shared_ptr<OctreeAttentionEstimation<PointInT, PointOutT>>;
  using ConstPtr = pcl::shared_ptr<const OctreeAttentionEstimation<PointInT, PointOutT>>;
  using PointCloudOut = pcl::PointCloud<PointOutT>;

  OctreeAttentionEstimation() { this->feature_name_ = "OctreeAttentionEstimation"; }

  /** Local features of every pyramid level as one cloud of PointOutT, finest level first. Needs a model whose
   *  pyramid width is PointOutT::descriptorSize() (PCL_ERROR and an empty output otherwise). */
  void compute(PointCloudOut& output);

  /** The same for a pyramid of any width: one OctreeLocalFeatures per level, finest first. */
  void computeLevels(std::vector<OctreeLocalFeatures>& output);

  const std::string& getClassName() const { return feature_name_; }

 private:
  std::string feature_name_;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/features/impl/octree_attention_estimation.hpp>
#endif
