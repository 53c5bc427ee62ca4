// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file model_estimator.h The model and preprocessing plumbing that GlobalDescriptorEstimation and
 *  OctreeAttentionEstimation share: which network, how clouds are preprocessed for it, and the input checks their
 *  initCompute() makes before any point is read. */
#include <string>

#include <pcl/pcl_base.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/features/descriptor_pipeline.h>

namespace pcl_hfl {

class ModelEstimator {
 public:
  /** The network (shared, read-only). Resets the preprocessing to the model config's. Without a call, compute()
   *  uses the shipped default model (pcl_hfl::defaultModel()). */
  void setModel(const HotFormerLoc::ConstPtr& model);
  HotFormerLoc::ConstPtr getModel() const { return pipeline_ ? pipeline_->getModelPtr() : nullptr; }

  /** Override the model's preprocessing (e.g. clouds that are already normalized). Call after setModel.
   *  \throws InvalidInputError without a model. */
  void setPreprocessing(const PreprocessingOptions& options);
  /** \throws InvalidInputError without a model. */
  const PreprocessingOptions& getPreprocessing() const;

 protected:
  /** PCL-style checks for an estimator named \p name: a model (the shipped default model when none was set), a
   *  non-empty input, every index inside the cloud. Reports the first problem with PCL_ERROR and returns false. */
  template <typename PointT>
  bool checkInput(const pcl::PointCloud<PointT>& input, const pcl::Indices& indices, const std::string& name);

  /** Sets the default model when none was set; false (with PCL_ERROR) when it is not installed. */
  bool ensureModel(const std::string& name);

  DescriptorPipeline::Ptr pipeline_;  ///< null until setModel (or the first compute with the default model)
};

}  // namespace pcl_hfl
