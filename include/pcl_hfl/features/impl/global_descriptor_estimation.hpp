#pragma once
#include <cmath>
#include <string>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>

namespace pcl_hfl {

template <typename PointT>
PointMatrix toPointMatrix(const pcl::PointCloud<PointT>& cloud, const pcl::Indices* indices) {
  const std::size_t n = indices ? indices->size() : cloud.size();
  PointMatrix m(static_cast<Eigen::Index>(n), 3);
  Eigen::Index rows = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const PointT& p = cloud[indices ? static_cast<std::size_t>((*indices)[i]) : i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    m.row(rows++) << p.x, p.y, p.z;
  }
  m.conservativeResize(rows, 3);
  return m;
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::setModel(const HotFormerLoc::ConstPtr& model) {
  if (model && model->getDescriptorSize() != PointOutT::descriptorSize())
    throw ModelError("the model gives " + std::to_string(model->getDescriptorSize()) +
                     "-d descriptors, the output point type holds " + std::to_string(PointOutT::descriptorSize()));
  model_ = model;
  pipeline_ = model ? std::make_shared<DescriptorPipeline>(model) : nullptr;
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::setPreprocessing(const PreprocessingOptions& options) {
  if (!pipeline_) throw InvalidInputError("GlobalDescriptorEstimation::setPreprocessing: call setModel first");
  pipeline_->setPreprocessing(options);
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::compute(PointCloudOut& output) {
  output.clear();
  if (!pipeline_) {
    PCL_ERROR("[pcl_hfl::%s::compute] No model given (setModel).\n", this->getClassName().c_str());
    return;
  }
  if (!this->input_ || this->input_->empty()) {
    PCL_ERROR("[pcl_hfl::%s::compute] No input cloud or an empty one.\n", this->getClassName().c_str());
    return;
  }
  computeFeature(output);
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::computeFeature(PointCloudOut& output) {
  output.clear();
  try {
    const bool use_indices = this->indices_ && !this->fake_indices_;
    const PointMatrix prepared = pipeline_->prepare(toPointMatrix(*this->input_, use_indices ? this->indices_.get() : nullptr));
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
  output.is_dense = true;
}

template <typename PointInT, typename PointOutT>
void GlobalDescriptorEstimation<PointInT, PointOutT>::computeBatch(const std::vector<PointCloudInConstPtr>& clouds,
                                                                   PointCloudOut& output, int batch_size) const {
  if (!pipeline_) throw InvalidInputError("GlobalDescriptorEstimation::computeBatch: no model given (setModel)");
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
  const std::size_t dim = static_cast<std::size_t>(pipeline_->getDescriptorSize());
  output.clear();
  output.resize(clouds.size());
  for (std::size_t i = 0; i < clouds.size(); ++i)
    std::copy(d.begin() + static_cast<std::ptrdiff_t>(i * dim), d.begin() + static_cast<std::ptrdiff_t>((i + 1) * dim),
              output[i].descriptor);
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
}

}  // namespace pcl_hfl
