// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <string>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/features/impl/model_estimator.hpp>

namespace pcl_hfl {

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::setModel(const HotFormerLoc::ConstPtr& model) {
  if (model && model->getDescriptorSize() != PointOutT::descriptorSize())
    throw ModelError("the model gives " + std::to_string(model->getDescriptorSize()) +
                     "-d descriptors, the output point type holds " + std::to_string(PointOutT::descriptorSize()));
  ModelEstimator::setModel(model);
}

template <typename PointInT, typename PointOutT>
bool GlobalDescriptorEstimation<PointInT, PointOutT>::initCompute() {
  if (!pcl::PCLBase<PointInT>::initCompute()) return false;
  return this->checkInput(*this->input_, *this->indices_, this->getClassName());
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::compute(PointCloudOut& output) {
  if (!initCompute()) {
    output.width = output.height = 0;
    output.clear();
    return;
  }
  output.header = this->input_->header;
  computeFeature(output);
  this->deinitCompute();
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::computeFeature(PointCloudOut& output) {
  output.clear();
  try {
    PreprocessingStats stats;
    const PointMatrix prepared = pipeline_->prepare(toPointMatrix(*this->input_, this->indices_.get()), &stats);
    if (stats.looksMisframed())
      PCL_WARN("[pcl_hfl::%s::compute] Only %zu of %zu points lie in the model's unit box after preprocessing, "
               "spanning %.3f of it: is the cloud in the frame and units the model expects (setPreprocessing: "
               "normalize, normalization_centre)?\n",
               this->getClassName().c_str(), static_cast<std::size_t>(prepared.rows()),
               stats.num_input - stats.num_cropped, stats.prepared_extent);
    const std::vector<float> d = pipeline_->describeBatch({prepared});
    PointOutT point;
    std::copy(d.begin(), d.end(), point.descriptor);
    output.push_back(point);
  } catch (const Exception& e) {
    PCL_ERROR("[pcl_hfl::%s::compute] %s\n", this->getClassName().c_str(), e.what());
    output.clear();
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = true;  // descriptors are finite (the network normalizes them)
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::computeBatch(const std::vector<PointCloudInConstPtr>& clouds,
                                                                   PointCloudOut& output, int batch_size) {
  if (!ensureModel(this->getClassName()))
    throw ModelError("GlobalDescriptorEstimation::computeBatch: no model set and no default model installed");
  std::vector<PointMatrix> prepared;
  prepared.reserve(clouds.size());
  for (std::size_t i = 0; i < clouds.size(); ++i) {
    if (!clouds[i]) throw InvalidInputError("cloud " + std::to_string(i) + " is null");
    try {
      prepared.push_back(pipeline_->prepare(toPointMatrix(*clouds[i])));
    } catch (const InvalidInputError& e) {
      throw InvalidInputError("cloud " + std::to_string(i) + ": " + e.what());
    }
  }
  const std::vector<float> d = pipeline_->describe(prepared, batch_size);
  const std::size_t size = static_cast<std::size_t>(pipeline_->getDescriptorSize());
  output.clear();
  output.resize(clouds.size());
  for (std::size_t i = 0; i < clouds.size(); ++i)
    std::copy(d.begin() + static_cast<std::ptrdiff_t>(i * size), d.begin() + static_cast<std::ptrdiff_t>((i + 1) * size),
              output[i].descriptor);
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
  output.is_dense = true;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_GlobalDescriptorEstimation(T) template class pcl_hfl::GlobalDescriptorEstimation<T>;
