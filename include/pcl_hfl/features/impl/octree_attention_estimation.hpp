#pragma once
#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/octree_attention_estimation.h>

namespace pcl_hfl {

template <typename PointInT>
void OctreeAttentionEstimation<PointInT>::compute(std::vector<OctreeLocalFeatures>& output) {
  output.clear();
  if (!this->initCompute()) return;
  if (!this->checkInput(*this->input_, *this->indices_, "OctreeAttentionEstimation")) return;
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
    PCL_ERROR("[pcl_hfl::OctreeAttentionEstimation::compute] %s\n", e.what());
    output.clear();
  }
  this->deinitCompute();
}

}  // namespace pcl_hfl
