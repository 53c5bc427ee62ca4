// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file global_descriptor_estimation.h HOTFormerLoc global descriptor of a point cloud, in the shape of PCL's
 *  global descriptors (VFH, ESF): pcl::Feature-like, the output is a cloud of exactly one signature point. */
#include <vector>

#include <pcl/features/feature.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/features/model_estimator.h>
#include <pcl_hfl/point_types.h>

namespace pcl_hfl {

/** Usage:
 *  \code
 *  auto model = std::make_shared<pcl_hfl::HotFormerLoc>(pcl_hfl::ModelConfig::preset("cs-wild-places"));
 *  model->loadWeights("hotformerloc_cs-wild-places.pth");
 *  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
 *  est.setModel(model);
 *  est.setInputCloud(cloud);
 *  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> out;
 *  est.compute(out);  // out.size() == 1, or 0 after a PCL_ERROR
 *  \endcode
 *  Non-finite points are skipped; setIndices() restricts the input as usual. As pcl::VFHEstimation, compute()
 *  runs initCompute() (input, indices inside the cloud, a model), copies the input's header and sets is_dense. */
template <typename PointInT, typename PointOutT = GlobalDescriptorSignature256>
class GlobalDescriptorEstimation : public pcl::Feature<PointInT, PointOutT>, public ModelEstimator {
 public:
  using Ptr = pcl::shared_ptr<GlobalDescriptorEstimation<PointInT, PointOutT>>;
  using ConstPtr = pcl::shared_ptr<const GlobalDescriptorEstimation<PointInT, PointOutT>>;
  using PointCloudIn = pcl::PointCloud<PointInT>;
  using PointCloudInConstPtr = typename PointCloudIn::ConstPtr;
  using PointCloudOut = typename pcl::Feature<PointInT, PointOutT>::PointCloudOut;

  GlobalDescriptorEstimation() {
    this->feature_name_ = "GlobalDescriptorEstimation";
    this->k_ = 1;  // pcl::Feature insists on a search parameter; a global descriptor does not use one
  }

  /** The network (shared, read-only). Resets the preprocessing to the model config's.
   *  \throws ModelError if the model's descriptor size differs from PointOutT's. */
  void setModel(const HotFormerLoc::ConstPtr& model);

  /** One descriptor point for the input cloud (shadows pcl::Feature::compute, which is not virtual). On misuse or
   *  bad input: PCL_ERROR and an empty output, as PCL's estimators do. */
  void compute(PointCloudOut& output);

  /** Many clouds: one output point per cloud, in order, run in consecutive octree batches of \p batch_size
   *  (1 = each cloud alone; the official evaluation used 128 or 256, spec §3.11).
   *  \throws InvalidInputError / ModelError naming the failing cloud's index. */
  void computeBatch(const std::vector<PointCloudInConstPtr>& clouds, PointCloudOut& output, int batch_size = 1);

 protected:
  /** PCLBase's checks plus: a model, a non-empty input, every index inside the cloud. No search tree is built (a
   *  global descriptor does not search neighbourhoods). */
  bool initCompute() override;
  void computeFeature(PointCloudOut& output) override;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/features/impl/global_descriptor_estimation.hpp>
#endif
