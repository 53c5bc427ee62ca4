#include <pcl_hfl/model/hotformerloc.h>

#include <cpuid.h>
#include <malloc.h>

#include <cstdlib>
#include <cstring>
#include <mutex>

#include <torch/csrc/autograd/grad_mode.h>

#include "model/network.h"
#include "model/torch_threads.h"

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
  explicit Impl(const ModelConfig& cfg) : net(cfg) { keepLargeBlocksInHeap(); }
  model::HotFormerLocNet net;
  Precision precision = Precision::kFloat32;
};

HotFormerLoc::HotFormerLoc(const ModelConfig& config, std::uint64_t seed) : impl_(std::make_unique<Impl>(config)) {
  impl_->net->initialise(seed);
  impl_->net->eval();
}

HotFormerLoc::HotFormerLoc(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HotFormerLoc HotFormerLoc::fromWeights(const ModelConfig& config, const std::string& path) {
  auto impl = std::make_unique<Impl>(config);
  model::loadWeightsFiles(*impl->net, {path});  // strict: every parameter is assigned, so none needs a random draw
  impl->net->eval();
  return HotFormerLoc(std::move(impl));
}

HotFormerLoc::~HotFormerLoc() = default;
HotFormerLoc::HotFormerLoc(HotFormerLoc&&) noexcept = default;
HotFormerLoc& HotFormerLoc::operator=(HotFormerLoc&&) noexcept = default;

void HotFormerLoc::loadWeights(const std::string& path) { loadAveragedWeights({path}); }

void HotFormerLoc::loadAveragedWeights(const std::vector<std::string>& paths) {
  model::loadWeightsFiles(*impl_->net, paths);
  impl_->net->setLowPrecision(impl_->precision == Precision::kBFloat16);  // the bf16 copies follow the weights
}

void HotFormerLoc::saveWeights(const std::string& path) const {
  model::saveStateDict(path, model::stateDictOf(*impl_->net));
}

void HotFormerLoc::requirePrecision(Precision precision) {
  if (precision != Precision::kBFloat16 || cpuHasBf16()) return;
  const char* emulate = std::getenv("PCL_HFL_BF16_EMULATION");
  if (emulate && std::strcmp(emulate, "1") == 0) return;
  throw ModelError("bf16 inference needs a CPU with AVX512_BF16 instructions, which this one lacks (oneDNN would "
                   "emulate bf16, slower than fp32); use --precision fp32, or set PCL_HFL_BF16_EMULATION=1 to run "
                   "it emulated anyway (to check agreement)");
}

void HotFormerLoc::setPrecision(Precision precision) {
  requirePrecision(precision);
  impl_->net->setLowPrecision(precision == Precision::kBFloat16);
  impl_->precision = precision;
}

Precision HotFormerLoc::getPrecision() const { return impl_->precision; }

const ModelConfig& HotFormerLoc::getConfig() const { return impl_->net->config; }

int HotFormerLoc::getDescriptorSize() const { return impl_->net->config.output_dim; }

std::vector<float> HotFormerLoc::computeDescriptors(const Octree& octree) const {
  c10::InferenceMode guard;
  const model::InferenceThreadScope threads;
  const auto ctx = model::buildOctreeContext(octree, impl_->net->config);
  const auto d = impl_->net->forward(ctx).contiguous();
  return {d.data_ptr<float>(), d.data_ptr<float>() + d.numel()};
}

std::vector<HotFormerLoc::LevelFeatures> HotFormerLoc::computeLocalFeatures(const Octree& octree) const {
  c10::InferenceMode guard;
  const model::InferenceThreadScope threads;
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
