// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file model_loading.h From command-line style choices (preset or config file, weights, overrides) to a ready
 *  model plus the identity that descriptor files record. Shared by the tools and the facade. */
#include <cstdint>
#include <optional>
#include <string>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/model/hotformerloc.h>

namespace pcl_hfl {

struct ModelSource {
  std::string preset = kDefaultPreset;    ///< used when config_path is empty (the shipped default model)
  std::string config_path;                ///< an official [MODEL] config instead of a preset
  std::string weights_path;               ///< .pth / .ckpt; empty: the config's own weights, or random_weights
  bool random_weights = false;            ///< seeded random weights: for testing pipelines, not for places
  std::uint64_t seed = 0;
  std::optional<int> octree_depth;        ///< overrides of the config's inference settings
  std::optional<bool> normalize_points;
  std::optional<std::string> coordinates;
  std::optional<double> crop_radius;
  std::optional<std::string> normalize_centre;  ///< "bbox" | "sensor" (ModelConfig::normalize_centre)
  Precision precision = Precision::kFloat32;  ///< see HotFormerLoc::setPrecision; recorded in the identity
};

struct LoadedModel {
  HotFormerLoc::Ptr model;
  PreprocessingOptions preprocessing;
  io::ModelIdentity identity;
};

/** The preset or config file with the source's overrides applied, validated. \throws ModelError / IOError. */
ModelConfig resolveModelConfig(const ModelSource& source);

/** Loads the weights without drawing random ones first. \throws ModelError / IOError / FormatError naming the file
 *  or key; ModelError for a precision this CPU cannot run (before anything is loaded). */
LoadedModel loadModel(const ModelSource& source);

/** The shipped default model (ModelSource{}: models/default.cfg and its weights, or $PCL_HFL_DEFAULT_MODEL), loaded
 *  once per process and shared: what the PCL estimators use when no model was set.
 *  \throws ModelError when it is not installed. */
const LoadedModel& defaultModel();

/** The identity loadModel would give, without building the network (reads the weights file only to digest it):
 *  lets tools decide what is left to do before paying for the model. \throws ModelError / IOError. */
io::ModelIdentity modelIdentity(const ModelSource& source);

}  // namespace pcl_hfl
