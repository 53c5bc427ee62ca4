// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file augmentation.h The official training augmentations (spec §5.5), seeded: per-sample `TrainTransform`
 *  (aug_mode 1 or 2) and the batch-wide `TrainSetTransform` (set_aug_mode 1 or 2). Clouds are N x 3 float. */
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/filters/rotation.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace training {

struct AugmentationOptions {
  int mode = 2;                   ///< 0 none, 1 without rotation (Oxford), 2 with rotation (CS-WP, WP, Campus)
  int set_mode = 2;               ///< 0 none, 1 small rotation then flip, 2 flip only
  bool normalize = true;          ///< normalization first (normalize_points), as normalizePoints does it:
  NormalizationCentre normalization_centre = NormalizationCentre::BoundingBox;
  double crop_radius = 0.0;       ///< the scale of NormalizationCentre::Sensor
  double jitter_sigma = 0.001, jitter_clip = 0.002;
  double remove_max_fraction = 0.1;  ///< RemoveRandomPoints: r ~ U(0, this), set to the origin
  double rotation_deg = 180.0;    ///< RandomRotation about z: theta ~ U(-this, this)
  double translation_sigma = 0.01;
  double block_probability = 0.4;
  double block_scale_min = 0.02, block_scale_max = 0.33, block_ratio_min = 0.3, block_ratio_max = 3.3;
  double set_rotation_deg = 5.0;  ///< set_mode 1
  double flip_x = 0.25, flip_y = 0.25;
};

class Augmenter {
 public:
  Augmenter(const AugmentationOptions& options, std::uint64_t seed) : options_(options), rng_(seed) {}

  /** Per-sample transform in the official order: [normalize], jitter, remove points, rotation (mode 2),
   *  translation, block removal; then the |p| <= 1 mask (and the unit-cylinder mask when \p cylindrical_mask).
   *  \throws InvalidInputError if the cloud is empty or nothing survives the mask. */
  PointMatrix sample(const PointMatrix& raw, bool cylindrical_mask = false);

  /** Set transform over every cloud of a batch at once (one draw for the whole batch). */
  void batch(std::vector<PointMatrix>& clouds);

  const AugmentationOptions& getOptions() const { return options_; }
  /** The random stream's state as text, for checkpoints; setState restores it. \throws InvalidInputError. */
  std::string getState() const;
  void setState(const std::string& state);

 private:
  AugmentationOptions options_;
  std::mt19937_64 rng_;
};

}  // namespace training
}  // namespace pcl_hfl
