// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <algorithm>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/octree_attention_estimation.h>
#include <pcl_hfl/features/impl/model_estimator.hpp>

namespace pcl_hfl {

template <typename PointInT, typename PointOutT>
void OctreeAttentionEstimation<PointInT, PointOutT>::computeLevels(std::vector<OctreeLocalFeatures>& output) {
  output.clear();
  if (!pcl::PCLBase<PointInT>::initCompute()) return;
  if (!this->checkInput(*this->input_, *this->indices_, feature_name_)) return;
  try {
    for (auto& level : pipeline_->localFeatures(toPointMatrix(*this->input_, this->indices_.get()))) {
      OctreeLocalFeatures out;
      out.depth = level.depth;
      out.channels = level.channels;
      out.features = std::move(level.features);
      out.centres.resize(static_cast<std::size_t>(level.centres.rows()));
      for (Eigen::Index i = 0; i < level.centres.rows(); ++i)
        out.centres[static_cast<std::size_t>(i)] = pcl::PointXYZ(level.centres(i, 0), level.centres(i, 1), level.centres(i, 2));
      out.centres.header = this->input_->header;
      output.push_back(std::move(out));
    }
  } catch (const Exception& e) {
    PCL_ERROR("[pcl_hfl::%s::compute] %s\n", feature_name_.c_str(), e.what());
    output.clear();
  }
  this->deinitCompute();
}

template <typename PointInT, typename PointOutT>
void OctreeAttentionEstimation<PointInT, PointOutT>::compute(PointCloudOut& output) {
  output.clear();
  if (pipeline_ && pipeline_->getModel().getConfig().channels.back() != PointOutT::descriptorSize()) {
    PCL_ERROR("[pcl_hfl::%s::compute] The model's pyramid is %d wide, the output point type holds %d (use "
              "computeLevels).\n", feature_name_.c_str(), pipeline_->getModel().getConfig().channels.back(),
              PointOutT::descriptorSize());
    return;
  }
  std::vector<OctreeLocalFeatures> levels;
  computeLevels(levels);
  for (const auto& level : levels) {
    for (std::size_t i = 0; i < level.centres.size(); ++i) {
      PointOutT p;
      p.x = level.centres[i].x;
      p.y = level.centres[i].y;
      p.z = level.centres[i].z;
      p.depth = level.depth;
      const float* f = level.features.data() + i * static_cast<std::size_t>(level.channels);
      std::copy(f, f + level.channels, p.feature);
      output.push_back(p);
    }
  }
  if (this->input_) output.header = this->input_->header;
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = true;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_OctreeAttentionEstimation(T) template class pcl_hfl::OctreeAttentionEstimation<T>;
