#pragma once
#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/features/octree_attention_estimation.h>

namespace pcl_hfl {

template <typename PointInT>
void OctreeAttentionEstimation<PointInT>::setModel(const HotFormerLoc::ConstPtr& model) {
  model_ = model;
  pipeline_ = model ? std::make_shared<DescriptorPipeline>(model) : nullptr;
}

template <typename PointInT>
void OctreeAttentionEstimation<PointInT>::setPreprocessing(const PreprocessingOptions& options) {
  if (!pipeline_) throw InvalidInputError("OctreeAttentionEstimation::setPreprocessing: call setModel first");
  pipeline_->setPreprocessing(options);
}

template <typename PointInT>
void OctreeAttentionEstimation<PointInT>::compute(std::vector<OctreeLocalFeatures>& output) {
  output.clear();
  if (!pipeline_) {
    PCL_ERROR("[pcl_hfl::OctreeAttentionEstimation::compute] No model given (setModel).\n");
    return;
  }
  if (!this->initCompute()) return;
  try {
    const bool use_indices = this->indices_ && !this->fake_indices_;
    for (auto& level : pipeline_->localFeatures(toPointMatrix(*this->input_, use_indices ? this->indices_.get() : nullptr))) {
      OctreeLocalFeatures out;
      out.depth = level.depth;
      out.channels = level.channels;
      out.features = std::move(level.features);
      out.centres.resize(static_cast<std::size_t>(level.centres.rows()));
      for (Eigen::Index i = 0; i < level.centres.rows(); ++i)
        out.centres[static_cast<std::size_t>(i)] = pcl::PointXYZ(level.centres(i, 0), level.centres(i, 1), level.centres(i, 2));
      output.push_back(std::move(out));
    }
  } catch (const Exception& e) {
    PCL_ERROR("[pcl_hfl::OctreeAttentionEstimation::compute] %s\n", e.what());
    output.clear();
  }
  this->deinitCompute();
}

}  // namespace pcl_hfl
