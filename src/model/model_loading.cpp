// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/model/model_loading.h>

#include <future>
#include <memory>
#include <mutex>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/digest.h>

#include "io/json_integer.h"
#include "model/model_source_json.h"

namespace pcl_hfl {

ModelConfig resolveModelConfig(const ModelSource& source) {
  ModelConfig config = source.config_path.empty() ? ModelConfig::preset(source.preset)
                                                  : ModelConfig::fromFile(source.config_path);
  if (source.octree_depth) config.octree_depth = *source.octree_depth;
  if (source.normalize_points) config.normalize_points = *source.normalize_points;
  if (source.coordinates) config.coordinates = *source.coordinates;
  if (source.crop_radius) config.crop_radius = *source.crop_radius;
  if (source.normalize_centre) config.normalize_centre = *source.normalize_centre;
  if (!config.inference_known && source.normalize_points) {  // the octree depth keeps its default (7) unless given
    config.inference_known = true;
    config.inference_origin = "the given overrides";
  }
  config.validate();
  return config;
}

namespace {

// The weights to load: those given, else those the config ships with.
std::string weightsOf(const ModelSource& source, const ModelConfig& config) {
  if (source.random_weights) return {};
  if (!source.weights_path.empty()) return source.weights_path;
  if (!config.weights_path.empty()) return config.weights_path;
  throw ModelError(source.config_path.empty() && source.preset == kDefaultPreset
                       ? "the default model is not installed (no models/default.cfg with its weights): give a model "
                         "(--preset/--model-config with --weights FILE), or --preset NAME --random-weights for pipeline tests"
                       : "no weights given (a .pth or .ckpt file)");
}

std::string weightsHashOf(const ModelSource& source, const ModelConfig& config) {
  return source.random_weights ? "random-seed-" + std::to_string(source.seed) : io::digestFileHex(weightsOf(source, config));
}

io::ModelIdentity identityOf(const ModelSource& source, const ModelConfig& config, std::string weights_hash) {
  io::ModelIdentity id;
  id.weights_hash = std::move(weights_hash);
  id.preset = source.config_path.empty() ? source.preset : std::string();
  // The structural fields that change descriptors; inference extras go into the preprocessing string.
  std::string structure;
  for (int c : config.channels) structure += "c" + std::to_string(c);
  for (int b : config.num_blocks) structure += "b" + std::to_string(b);
  for (int h : config.num_heads) structure += "h" + std::to_string(h);
  for (int k : config.k_pooled_tokens) structure += "k" + std::to_string(k);
  structure += "K" + std::to_string(config.patch_size) + "A" + config.adape_mode + "o" + std::to_string(config.output_dim) +
               "f" + std::to_string(config.feature_size) + "n" + std::to_string(config.normalize_embeddings);
  id.config_hash = io::digestHex(structure);
  id.preprocessing = std::string("normalise=") + (config.normalize_points ? config.normalize_centre : "none") +
                     ";coords=" + config.coordinates + ";depth=" + std::to_string(config.octree_depth);
  if (config.crop_radius > 0.0) {  // absent otherwise, so identities of uncropped models stay as they were
    std::ostringstream radius;
    radius << config.crop_radius;
    id.preprocessing += ";crop=" + radius.str();
  }
  if (config.height_band > 0.0) {
    std::ostringstream band;
    band << config.height_band;
    id.preprocessing += ";band=" + band.str();
  }
  if (config.yaw_alignment != "none") id.preprocessing += ";yaw=" + config.yaw_alignment;
  id.precision = toString(source.precision);
  return id;
}

}  // namespace

io::ModelIdentity modelIdentity(const ModelSource& source) {
  const ModelConfig config = resolveModelConfig(source);
  (void)config.preprocessing();  // refuses unknown inference settings, as loadModel does
  return identityOf(source, config, weightsHashOf(source, config));
}

LoadedModel loadModel(const ModelSource& source) {
  const ModelConfig config = resolveModelConfig(source);
  LoadedModel out;
  out.preprocessing = config.preprocessing();
  HotFormerLoc::requirePrecision(source.precision);
  if (source.random_weights) {
    out.identity = identityOf(source, config, weightsHashOf(source, config));
    out.model = std::make_shared<HotFormerLoc>(config, source.seed);
  } else {
    const std::string weights = weightsOf(source, config);
    // The digest's streamed pass over the file runs on a thread of its own beside the loading (which maps the same
    // file and checks its records' CRCs): 0.05-0.1 s off a one-shot describe with full-size weights.
    std::future<std::string> digest = std::async(std::launch::async, io::digestFileHex, weights);
    try {
      out.model = std::make_shared<HotFormerLoc>(HotFormerLoc::fromWeights(config, weights));
    } catch (const ModelError& e) {  // the key is named; say which file and model too
      throw ModelError("weights '" + weights + "' do not fit the " +
                       (source.config_path.empty() ? "preset '" + source.preset + "'" : "config '" + source.config_path + "'") +
                       ": " + e.what());
    }
    out.identity = identityOf(source, config, digest.get());
  }
  out.model->setPrecision(source.precision);
  return out;
}

const LoadedModel& defaultModel() {
  static std::mutex mutex;
  static std::unique_ptr<LoadedModel> loaded;
  std::lock_guard<std::mutex> lock(mutex);
  if (!loaded) loaded = std::make_unique<LoadedModel>(loadModel(ModelSource()));
  return *loaded;
}

nlohmann::json toJson(const ModelSource& s) {
  nlohmann::json j = {{"preset", s.preset}, {"config_path", s.config_path}, {"weights_path", s.weights_path},
                      {"random_weights", s.random_weights}, {"seed", s.seed},
                      {"precision", toString(s.precision)}};
  if (s.octree_depth) j["octree_depth"] = *s.octree_depth;
  if (s.normalize_points) j["normalize_points"] = *s.normalize_points;
  if (s.coordinates) j["coordinates"] = *s.coordinates;
  if (s.crop_radius) j["crop_radius"] = *s.crop_radius;
  if (s.normalize_centre) j["normalize_centre"] = *s.normalize_centre;
  return j;
}

ModelSource modelSourceFromJson(const nlohmann::json& j) {
  ModelSource s;
  s.preset = j.at("preset").get<std::string>();
  s.config_path = j.at("config_path").get<std::string>();
  s.weights_path = j.at("weights_path").get<std::string>();
  s.random_weights = j.at("random_weights").get<bool>();
  s.seed = io::jsonInteger<std::uint64_t>(j, "seed", "model source");
  if (j.contains("octree_depth")) s.octree_depth = io::jsonInteger<int>(j, "octree_depth", "model source");
  if (j.contains("normalize_points")) s.normalize_points = j.at("normalize_points").get<bool>();
  if (j.contains("coordinates")) s.coordinates = j.at("coordinates").get<std::string>();
  if (j.contains("crop_radius")) s.crop_radius = j.at("crop_radius").get<double>();
  if (j.contains("normalize_centre")) s.normalize_centre = j.at("normalize_centre").get<std::string>();
  if (j.contains("precision")) s.precision = parsePrecision(j.at("precision").get<std::string>());
  return s;
}

}  // namespace pcl_hfl
