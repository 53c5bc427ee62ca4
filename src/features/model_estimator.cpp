#include <pcl_hfl/features/model_estimator.h>

#include <pcl_hfl/exceptions.h>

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

}  // namespace pcl_hfl
