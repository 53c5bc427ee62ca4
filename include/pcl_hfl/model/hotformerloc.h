// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file hotformerloc.h The HOTFormerLoc network behind a LibTorch-free interface.
 *
 * Computes official-parity global descriptors (spec §3) and the per-level local features from a built Octree.
 * Descriptors depend on the composition of the batch held by the octree (spec §3.11): the first cloud of a batch
 * matches its single-cloud result, later ones see their batch mates through shared windows.
 */
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/model_config.h>
#include <pcl_hfl/octree/octree.h>

namespace pcl_hfl {

/** Arithmetic of the network's matrix products. Part of a descriptor's model identity. */
enum class Precision {
  kFloat32,   ///< float32 throughout: the official arithmetic (default)
  kBFloat16,  ///< linear layers and octree convolutions multiply bf16 inputs and weights (oneDNN), the rest float32
};

/** "fp32" or "bf16". */
std::string toString(Precision precision);
/** Inverse of toString. \throws InvalidInputError naming the accepted values. */
Precision parsePrecision(const std::string& name);
/** Whether this CPU has bf16 dot-product instructions (AVX512_BF16). Without them oneDNN emulates bf16, which is
 *  slower than float32 (measured 2.2x on an AVX-512 Skylake). */
bool cpuHasBf16();

class HotFormerLoc {
 public:
  using Ptr = std::shared_ptr<HotFormerLoc>;
  using ConstPtr = std::shared_ptr<const HotFormerLoc>;

  /** Local features of one pyramid level, rows in the octree's order at that depth. */
  struct LevelFeatures {
    int depth = 0;
    int channels = 0;
    std::vector<float> features;  ///< N_d x channels, row-major
  };

  /** Build the network of \p config with deterministic random weights drawn from \p seed.
   *  \throws ModelError if the config is invalid. */
  explicit HotFormerLoc(const ModelConfig& config, std::uint64_t seed = 0);
  /** The network of \p config with the weights of \p path (see loadWeights), without drawing random weights first.
   *  \throws ModelError, IOError, FormatError as the constructor and loadWeights. */
  static HotFormerLoc fromWeights(const ModelConfig& config, const std::string& path);
  ~HotFormerLoc();
  HotFormerLoc(HotFormerLoc&&) noexcept;
  HotFormerLoc& operator=(HotFormerLoc&&) noexcept;

  /** Load official weights strictly: a .pth state dict or a .ckpt training checkpoint ('model_state_dict').
   *  \throws IOError / FormatError for unreadable files, ModelError for a missing, unexpected or mis-shaped key. */
  void loadWeights(const std::string& path);
  /** The element-wise mean of the weights of several files of one network (checkpoints of one training run, each
   *  read as loadWeights does). \throws as loadWeights, and ModelError for files that hold different networks. */
  void loadAveragedWeights(const std::vector<std::string>& paths);
  /** Writes the current weights in the official .pth layout (torch.save of an OrderedDict state dict), which
   *  loadWeights and Python's torch.load + load_state_dict read. Atomic. \throws IOError. */
  void saveWeights(const std::string& path) const;

  /** Switches the arithmetic of the matrix products (bf16 keeps bf16 copies of the weights: +50% weight memory).
   *  \throws ModelError for bf16 on a CPU without bf16 instructions (see requirePrecision). */
  void setPrecision(Precision precision);
  Precision getPrecision() const;
  /** \throws ModelError if \p precision cannot run fast here: bf16 without AVX512_BF16, unless the environment sets
   *  PCL_HFL_BF16_EMULATION=1 (emulated bf16: slower than fp32, for checking agreement on such machines). */
  static void requirePrecision(Precision precision);

  const ModelConfig& getConfig() const;
  int getDescriptorSize() const;

  /** Descriptors of every cloud of the octree's batch: B x getDescriptorSize(), row-major, L2-normalized when the
   *  config's normalize_embeddings is set. \throws InvalidInputError if the octree depth differs from the config. */
  std::vector<float> computeDescriptors(const Octree& octree) const;

  /** Local features after the HOTFormer stage, finest pyramid level first. */
  std::vector<LevelFeatures> computeLocalFeatures(const Octree& octree) const;

 private:
  struct Impl;
  explicit HotFormerLoc(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace pcl_hfl
