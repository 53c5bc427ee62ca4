// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file model_config.h HOTFormerLoc model configuration: the official `[MODEL]` key=value format plus the
 *  inference settings of the official training config (spec §1).
 *
 * A file has a `[MODEL]` section (keys of `HFL: misc/utils.py::ModelParams`) and optionally an `[INFERENCE]`
 * section holding octree_depth, normalize_points, val_batch_size (coordinates may sit in either section, as it does
 * in the released model configs). Unknown keys and sections are rejected, so a typo never silently changes the
 * network. A file without inference settings (the released `*_cfg.txt` are [MODEL] only) takes those of the preset
 * with the same model name (e.g. `HOTFormerLoc-CSWildPlaces`), the official evaluation settings of its dataset.
 */
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/filters/preprocessing.h>

namespace pcl_hfl {

/** The preset tools and classes use when no model is given: the shipped default model (models/default.cfg and
 *  its weights), or the config file $PCL_HFL_DEFAULT_MODEL names. */
constexpr const char* kDefaultPreset = "default";

struct ModelConfig {
  using Ptr = std::shared_ptr<ModelConfig>;
  using ConstPtr = std::shared_ptr<const ModelConfig>;

  // ---- [MODEL] (names as in the official files) ----
  std::string model = "HOTFormerLoc";
  std::vector<int> channels{128, 256};      ///< [OctFormer stage, HOTFormer levels]
  std::vector<int> num_blocks{4, 10};       ///< [OctFormer blocks, HOTFormer iterations]
  std::vector<int> num_heads{8, 16};
  int num_pyramid_levels = 3;
  int num_octf_levels = 1;
  int ct_size = 1;
  bool ct_propagation = false;
  std::string adape_mode;                   ///< "cov", or empty when ADaPE is off (key ADaPE_mode)
  int patch_size = 64;                      ///< K
  int dilation = 4;
  std::string input_features = "P";
  bool downsample_input_embeddings = true;
  int num_input_downsamples = 2;
  bool disable_rpe = false;                 ///< key disable_RPE
  bool grad_checkpoint = false;             ///< training only
  std::string conv_norm = "layernorm";
  double drop_path = 0.5;                   ///< training only
  int feature_size = 256;
  int output_dim = 256;
  std::string pooling = "PyramidAttnPoolMixer";
  std::vector<int> k_pooled_tokens{74, 36, 18};
  std::string coordinates = "cartesian";    ///< "cartesian" or "cylindrical"
  bool normalize_embeddings = true;

  // ---- inference extras (from the official training config) ----
  int octree_depth = 7;
  bool normalize_points = false;
  int val_batch_size = 128;
  double crop_radius = 0.0;  ///< pcl_hfl extension: PreprocessingOptions::crop_radius (0 = the official pipeline)
  std::string yaw_alignment = "none";  ///< pcl_hfl extension: PreprocessingOptions::yaw_alignment
  /** pcl_hfl extension: PreprocessingOptions::normalization_centre, "bbox" (official) or "sensor" (needs crop_radius). */
  std::string normalize_centre = "bbox";
  double height_band = 0.0;  ///< pcl_hfl extension: PreprocessingOptions::height_band (0 = the official pipeline)
  /** False for a [MODEL]-only file whose model name matches no preset (an official *_cfg.txt of another name):
   *  its octree depth and normalization are unknown until set, and preprocessing() refuses. */
  bool inference_known = true;
  /** Where the inference settings came from (the file, or the preset of the same model name), for messages. */
  std::string inference_origin;
  /** The weights this config ships with ([INFERENCE] weights, relative to the config's folder): the default model
   *  names its .pth this way. Empty for the official configs (their weights are given with --weights). */
  std::string weights_path;

  /** Parse a config file. \throws IOError if unreadable, ModelError on syntax, unknown keys or invalid values. */
  static ModelConfig fromFile(const std::string& path);
  /** Parse config text; \p origin names the source in error messages. */
  static ModelConfig fromString(const std::string& text, const std::string& origin = "<string>");
  /** A shipped preset by name (e.g. "cs-wild-places"), searched in $PCL_HFL_MODELS_DIR, the source tree's models/
   *  and the installed data directory. \throws ModelError naming the known presets if absent. */
  static ModelConfig preset(const std::string& name);
  /** Names of all presets found, sorted. */
  static std::vector<std::string> presetNames();

  /** Check structural consistency. \throws ModelError with the offending key. */
  void validate() const;

  /** Depth of the stem output / OctFormer stage: octree_depth - num_input_downsamples. */
  int getStageDepth() const { return octree_depth - num_input_downsamples; }
  /** Depth of pyramid level j (j = 0 is the finest): stage depth - 1 - j. */
  int getPyramidDepth(int j) const { return getStageDepth() - 1 - j; }
  bool useAdape() const { return !adape_mode.empty(); }
  /** The inference preprocessing this config asks for (normalize_points, coordinates, crop_radius,
   *  height_band, yaw_alignment): the one
   *  derivation DescriptorPipeline, loadModel and the trainer use. */
  PreprocessingOptions preprocessing() const;
  bool cylindrical() const { return coordinates == "cylindrical"; }
};

}  // namespace pcl_hfl
