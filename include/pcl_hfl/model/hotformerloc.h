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
  ~HotFormerLoc();
  HotFormerLoc(HotFormerLoc&&) noexcept;
  HotFormerLoc& operator=(HotFormerLoc&&) noexcept;

  /** Load official weights strictly: a .pth state dict or a .ckpt training checkpoint ('model_state_dict').
   *  \throws IOError / FormatError for unreadable files, ModelError for a missing, unexpected or mis-shaped key. */
  void loadWeights(const std::string& path);

  const ModelConfig& getConfig() const;
  int getDescriptorSize() const;

  /** Descriptors of every cloud of the octree's batch: B x getDescriptorSize(), row-major, L2-normalised when the
   *  config's normalize_embeddings is set. \throws InvalidInputError if the octree depth differs from the config. */
  std::vector<float> computeDescriptors(const Octree& octree) const;

  /** Local features after the HOTFormer stage, finest pyramid level first. */
  std::vector<LevelFeatures> computeLocalFeatures(const Octree& octree) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pcl_hfl
