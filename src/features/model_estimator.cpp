// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/features/model_estimator.h>

#include <pcl/console/print.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/model_loading.h>

namespace pcl_hfl {

void ModelEstimator::setModel(const HotFormerLoc::ConstPtr& model) {
  pipeline_ = model ? std::make_shared<DescriptorPipeline>(model) : nullptr;
}

void ModelEstimator::setPreprocessing(const PreprocessingOptions& options) {
  if (!pipeline_) throw InvalidInputError("setPreprocessing: call setModel first");
  pipeline_->setPreprocessing(options);
}

const PreprocessingOptions& ModelEstimator::getPreprocessing() const {
  if (!pipeline_) throw InvalidInputError("getPreprocessing: call setModel first");
  return pipeline_->getPreprocessing();
}

bool ModelEstimator::ensureModel(const std::string& name) {
  if (pipeline_) return true;
  try {
    const LoadedModel& model = defaultModel();
    setModel(model.model);
    pipeline_->setPreprocessing(model.preprocessing);
    return true;
  } catch (const Exception& e) {
    PCL_ERROR("[pcl_hfl::%s::initCompute] No model set and no default model: %s\n", name.c_str(), e.what());
    return false;
  }
}

}  // namespace pcl_hfl
