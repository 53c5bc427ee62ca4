// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/model/hotformerloc.h>

#include <cpuid.h>
#include <malloc.h>

#include <cstdlib>
#include <cstring>
#include <mutex>

#include "model/inference_network.h"
#include "model/inference_threads.h"
#include "model/network_structure.h"
#include "model/octree_context.h"
#include "model/state_dict.h"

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

std::string toString(Precision precision) { return precision == Precision::kBFloat16 ? "bf16" : "fp32"; }

Precision parsePrecision(const std::string& name) {
  if (name == "fp32") return Precision::kFloat32;
  if (name == "bf16") return Precision::kBFloat16;
  throw InvalidInputError("unknown precision '" + name + "' (fp32 or bf16)");
}

bool cpuHasBf16() {
  unsigned a = 0, b = 0, c = 0, d = 0;
  // CPUID.(EAX=7, ECX=1):EAX bit 5 is AVX512_BF16; the OS must also save AVX-512 state (libgcc checks XCR0).
  if (!__get_cpuid_count(7, 1, &a, &b, &c, &d)) return false;
  return (a & (1u << 5)) != 0 && __builtin_cpu_supports("avx512f");
}

struct HotFormerLoc::Impl {
  Impl(const ModelConfig& cfg, model::NetworkStructure structure, model::NetworkWeights weights)
      : config(cfg), net(std::move(structure), std::move(weights)) {
    keepLargeBlocksInHeap();
  }
  ModelConfig config;
  model::InferenceNetwork net;
  Precision precision = Precision::kFloat32;
};

namespace {
ModelConfig validated(ModelConfig config) {
  config.validate();
  return config;
}
}  // namespace

HotFormerLoc::HotFormerLoc(const ModelConfig& config, std::uint64_t seed) {
  const ModelConfig cfg = validated(config);
  auto structure = model::describeNetwork(cfg);
  auto weights = model::NetworkWeights::random(structure, seed);
  impl_ = std::make_unique<Impl>(cfg, std::move(structure), std::move(weights));
}

HotFormerLoc::HotFormerLoc(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HotFormerLoc HotFormerLoc::fromWeights(const ModelConfig& config, const std::string& path) {
  const ModelConfig cfg = validated(config);
  auto structure = model::describeNetwork(cfg);
  auto weights = model::NetworkWeights::fromStateDict(structure, model::readStateDict(path));
  return HotFormerLoc(std::make_unique<Impl>(cfg, std::move(structure), std::move(weights)));
}

HotFormerLoc::~HotFormerLoc() = default;
HotFormerLoc::HotFormerLoc(HotFormerLoc&&) noexcept = default;
HotFormerLoc& HotFormerLoc::operator=(HotFormerLoc&&) noexcept = default;

void HotFormerLoc::loadWeights(const std::string& path) { loadAveragedWeights({path}); }

void HotFormerLoc::loadAveragedWeights(const std::vector<std::string>& paths) {
  model::NetworkStructure structure = impl_->net.structure();
  auto weights = model::NetworkWeights::fromStateDict(structure, model::readAveragedStateDict(paths));
  model::InferenceNetwork net(std::move(structure), std::move(weights));
  net.setLowPrecision(impl_->precision == Precision::kBFloat16);  // the bf16 copies follow the weights
  impl_->net = std::move(net);
}

void HotFormerLoc::saveWeights(const std::string& path) const {
  model::writeStateDict(path, impl_->net.weights().toStateDict());
}

void HotFormerLoc::requirePrecision(Precision precision) {
  if (precision != Precision::kBFloat16 || cpuHasBf16()) return;
  const char* emulate = std::getenv("PCL_HFL_BF16_EMULATION");
  if (emulate && std::strcmp(emulate, "1") == 0) return;
  throw ModelError("bf16 products need a CPU with AVX512_BF16 instructions, which this one lacks (oneDNN would "
                   "emulate bf16, slower than fp32); use --precision fp32, or set PCL_HFL_BF16_EMULATION=1 to run "
                   "it emulated anyway (to check agreement)");
}

void HotFormerLoc::setPrecision(Precision precision) {
  requirePrecision(precision);
  impl_->net.setLowPrecision(precision == Precision::kBFloat16);
  impl_->precision = precision;
}

Precision HotFormerLoc::getPrecision() const { return impl_->precision; }

const ModelConfig& HotFormerLoc::getConfig() const { return impl_->config; }

int HotFormerLoc::getDescriptorSize() const { return impl_->config.output_dim; }

std::vector<float> HotFormerLoc::computeDescriptors(const Octree& octree) const {
  const model::InferenceThreadScope threads;
  return impl_->net.descriptors(model::buildOctreeContext(octree, impl_->config));
}

std::vector<HotFormerLoc::LevelFeatures> HotFormerLoc::computeLocalFeatures(const Octree& octree) const {
  const model::InferenceThreadScope threads;
  const auto ctx = model::buildOctreeContext(octree, impl_->config);
  const auto feats = impl_->net.localFeatures(ctx);
  std::vector<LevelFeatures> out;
  for (std::size_t j = 0; j < feats.size(); ++j)
    out.push_back({ctx.levels[j].depth, static_cast<int>(feats[j].cols()),
                   std::vector<float>(feats[j].data(), feats[j].data() + feats[j].size())});
  return out;
}

}  // namespace pcl_hfl
