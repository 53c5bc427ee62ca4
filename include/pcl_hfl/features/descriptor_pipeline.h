// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file descriptor_pipeline.h Raw points -> preprocessing -> octree -> network -> descriptors: the one path that the
 *  PCL classes, the tools and the place-recognition facade share. */
#include <memory>
#include <vector>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/octree/octree.h>

namespace pcl_hfl {

/** Local features of one pyramid level with the octant centres mapped back to the input frame. */
struct LocalFeatureLevel {
  int depth = 0;
  int channels = 0;
  PointMatrix centres;          ///< N x 3, input frame (metres for raw clouds)
  std::vector<float> features;  ///< N x channels, row-major, rows aligned with centres
};

class DescriptorPipeline {
 public:
  using Ptr = std::shared_ptr<DescriptorPipeline>;
  using ConstPtr = std::shared_ptr<const DescriptorPipeline>;

  /** Preprocessing defaults to the model config's (normalize_points, coordinates). */
  explicit DescriptorPipeline(HotFormerLoc::ConstPtr model);

  void setPreprocessing(const PreprocessingOptions& options) { preprocessing_ = options; }
  const PreprocessingOptions& getPreprocessing() const { return preprocessing_; }
  const HotFormerLoc& getModel() const { return *model_; }
  const HotFormerLoc::ConstPtr& getModelPtr() const { return model_; }
  int getDescriptorSize() const { return model_->getDescriptorSize(); }

  /** Official evaluation preprocessing of one raw cloud. \throws InvalidInputError (empty, NaN, nothing left). */
  PointMatrix prepare(const PointMatrixView& raw, PreprocessingStats* stats = nullptr) const;

  /** Descriptors of prepared clouds run as ONE octree batch (B x dim row-major). */
  std::vector<float> describeBatch(const std::vector<PointMatrix>& prepared) const;

  /** Descriptors of prepared clouds in consecutive chunks of \p batch_size, as the official evaluation batches them
   *  (spec §3.11). batch_size 1 is the batch-independent definition. */
  std::vector<float> describe(const std::vector<PointMatrix>& prepared, int batch_size = 1) const;

  /** Per-level local features of one raw cloud (finest level first). */
  std::vector<LocalFeatureLevel> localFeatures(const PointMatrix& raw) const;

 private:
  HotFormerLoc::ConstPtr model_;
  PreprocessingOptions preprocessing_;
};

}  // namespace pcl_hfl
