#include <pcl_hfl/model/hotformerloc.h>

#include <malloc.h>

#include <mutex>

#include <torch/csrc/autograd/grad_mode.h>

#include "model/network.h"

namespace pcl_hfl {

namespace {

/** glibc returns freed blocks above its mmap/trim thresholds to the kernel, so every forward pass would page-fault
 *  its multi-MiB temporaries back in (measured: ~35% of the inference time). Keep them in the heap instead. */
void keepLargeBlocksInHeap() {
  static std::once_flag once;
  std::call_once(once, [] {
    mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's maximum on 64-bit
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
  });
}

}  // namespace

struct HotFormerLoc::Impl {
  explicit Impl(const ModelConfig& cfg) : net(cfg) {}
  model::HotFormerLocNet net;
};

HotFormerLoc::HotFormerLoc(const ModelConfig& config, std::uint64_t seed) : impl_(std::make_unique<Impl>(config)) {
  keepLargeBlocksInHeap();
  impl_->net->initialise(seed);
  impl_->net->eval();
}

HotFormerLoc::~HotFormerLoc() = default;
HotFormerLoc::HotFormerLoc(HotFormerLoc&&) noexcept = default;
HotFormerLoc& HotFormerLoc::operator=(HotFormerLoc&&) noexcept = default;

void HotFormerLoc::loadWeights(const std::string& path) { model::loadWeightsFile(*impl_->net, path); }

const ModelConfig& HotFormerLoc::getConfig() const { return impl_->net->config; }

int HotFormerLoc::getDescriptorSize() const { return impl_->net->config.output_dim; }

std::vector<float> HotFormerLoc::computeDescriptors(const Octree& octree) const {
  c10::InferenceMode guard;
  const auto ctx = model::buildOctreeContext(octree, impl_->net->config);
  const auto d = impl_->net->forward(ctx).contiguous();
  return {d.data_ptr<float>(), d.data_ptr<float>() + d.numel()};
}

std::vector<HotFormerLoc::LevelFeatures> HotFormerLoc::computeLocalFeatures(const Octree& octree) const {
  c10::InferenceMode guard;
  const auto ctx = model::buildOctreeContext(octree, impl_->net->config);
  const auto feats = impl_->net->localFeatures(ctx);
  std::vector<LevelFeatures> out;
  for (std::size_t j = 0; j < feats.size(); ++j) {
    const auto f = feats[j].contiguous();
    out.push_back({ctx.levels[j].depth, static_cast<int>(f.size(1)),
                   std::vector<float>(f.data_ptr<float>(), f.data_ptr<float>() + f.numel())});
  }
  return out;
}

}  // namespace pcl_hfl
