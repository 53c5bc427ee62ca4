// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/features/descriptor_pipeline.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/descriptor_file.h>

namespace pcl_hfl {

DescriptorPipeline::DescriptorPipeline(HotFormerLoc::ConstPtr model) : model_(std::move(model)) {
  if (!model_) throw InvalidInputError("DescriptorPipeline needs a model");
  preprocessing_ = model_->getConfig().preprocessing();
}

PointMatrix DescriptorPipeline::prepare(const PointMatrixView& raw, PreprocessingStats* stats) const {
  return preparePoints(raw, preprocessing_, stats);
}

std::vector<float> DescriptorPipeline::describeBatch(const std::vector<PointMatrix>& prepared) const {
  Octree octree(model_->getConfig().octree_depth);
  octree.build(prepared);
  std::vector<float> out = model_->computeDescriptors(octree);
  // What no descriptor file takes: NaN or infinite values (bad weights or input); and a zero vector from a model
  // that normalizes its embeddings (it normalized nothing: the vector carries no place).
  const std::size_t dim = static_cast<std::size_t>(getDescriptorSize());
  for (std::size_t b = 0; b < prepared.size(); ++b) {
    const float* row = out.data() + b * dim;
    const std::string name = "batch item " + std::to_string(b);
    io::validateDescriptorValues(row, dim, name);
    if (model_->getConfig().normalize_embeddings && std::all_of(row, row + dim, [](float v) { return v == 0.0f; }))
      throw InvalidInputError("descriptor '" + name + "' is zero although the model normalizes its descriptors");
  }
  return out;
}

std::vector<float> DescriptorPipeline::describe(const std::vector<PointMatrix>& prepared, int batch_size) const {
  if (batch_size < 1) throw InvalidInputError("batch size must be >= 1, got " + std::to_string(batch_size));
  std::vector<float> out;
  out.reserve(prepared.size() * static_cast<std::size_t>(getDescriptorSize()));
  for (std::size_t first = 0; first < prepared.size(); first += static_cast<std::size_t>(batch_size)) {
    const std::size_t last = std::min(prepared.size(), first + static_cast<std::size_t>(batch_size));
    const std::vector<PointMatrix> chunk(prepared.begin() + static_cast<std::ptrdiff_t>(first),
                                         prepared.begin() + static_cast<std::ptrdiff_t>(last));
    const auto d = describeBatch(chunk);
    out.insert(out.end(), d.begin(), d.end());
  }
  return out;
}

std::vector<LocalFeatureLevel> DescriptorPipeline::localFeatures(const PointMatrix& raw) const {
  PreprocessingStats stats;
  const PointMatrix prepared = prepare(raw, &stats);
  Octree octree(model_->getConfig().octree_depth);
  octree.build({prepared});
  const bool cylindrical = preprocessing_.coordinates == CoordinateSystem::Cylindrical;
  std::vector<LocalFeatureLevel> out;
  for (auto& level : model_->computeLocalFeatures(octree)) {
    const OctreeLevel& lv = octree.getLevel(level.depth);
    LocalFeatureLevel l;
    l.depth = level.depth;
    l.channels = level.channels;
    l.features = std::move(level.features);
    l.centres.resize(static_cast<Eigen::Index>(lv.size()), 3);
    const float cell = std::ldexp(1.0f, 1 - level.depth);
    for (std::size_t i = 0; i < lv.size(); ++i) {
      float c[3];
      for (int a = 0; a < 3; ++a) c[a] = (static_cast<float>(lv.xyz[3 * i + static_cast<std::size_t>(a)]) + 0.5f) * cell - 1.0f;
      if (cylindrical) {
        const float cyl[3] = {c[0], c[1], c[2]};
        cylindricalToCartesian(cyl, c);
      }
      l.centres.row(static_cast<Eigen::Index>(i)) = stats.transform.inverse(Eigen::Vector3f(c[0], c[1], c[2])).transpose();
    }
    out.push_back(std::move(l));
  }
  return out;
}

}  // namespace pcl_hfl
