#include <pcl_hfl/features/model_loading.h>

#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/digest.h>

namespace pcl_hfl {

ModelConfig resolveModelConfig(const ModelSource& source) {
  ModelConfig config = source.config_path.empty() ? ModelConfig::preset(source.preset)
                                                  : ModelConfig::fromFile(source.config_path);
  if (source.octree_depth) config.octree_depth = *source.octree_depth;
  if (source.normalize_points) config.normalize_points = *source.normalize_points;
  if (source.coordinates) config.coordinates = *source.coordinates;
  if (source.crop_radius) config.crop_radius = *source.crop_radius;
  config.validate();
  return config;
}

LoadedModel loadModel(const ModelSource& source) {
  const ModelConfig config = resolveModelConfig(source);

  LoadedModel out;
  out.model = std::make_shared<HotFormerLoc>(config, source.seed);
  if (source.random_weights) {
    out.identity.weights_hash = "random-seed-" + std::to_string(source.seed);
  } else {
    if (source.weights_path.empty()) throw ModelError("no weights given (a .pth or .ckpt file)");
    try {
      out.model->loadWeights(source.weights_path);
    } catch (const ModelError& e) {  // the key is named; say which file and model too
      throw ModelError("weights '" + source.weights_path + "' do not fit the " +
                       (source.config_path.empty() ? "preset '" + source.preset + "'" : "config '" + source.config_path + "'") +
                       ": " + e.what());
    }
    out.identity.weights_hash = io::digestFileHex(source.weights_path);
  }
  out.preprocessing.normalize = config.normalize_points;
  out.preprocessing.coordinates = parseCoordinateSystem(config.coordinates);
  out.preprocessing.crop_radius = config.crop_radius;
  out.identity.preset = source.config_path.empty() ? source.preset : std::string();
  // The structural fields that change descriptors; inference extras go into the preprocessing string.
  std::string structure;
  for (int c : config.channels) structure += "c" + std::to_string(c);
  for (int b : config.num_blocks) structure += "b" + std::to_string(b);
  for (int h : config.num_heads) structure += "h" + std::to_string(h);
  for (int k : config.k_pooled_tokens) structure += "k" + std::to_string(k);
  structure += "K" + std::to_string(config.patch_size) + "A" + config.adape_mode + "o" + std::to_string(config.output_dim) +
               "f" + std::to_string(config.feature_size) + "n" + std::to_string(config.normalize_embeddings);
  out.identity.config_hash = io::digestHex(structure);
  out.identity.preprocessing = std::string("normalise=") + (config.normalize_points ? "bbox" : "none") +
                               ";coords=" + config.coordinates + ";depth=" + std::to_string(config.octree_depth);
  if (config.crop_radius > 0.0) {  // absent otherwise, so identities of uncropped models stay as they were
    std::ostringstream radius;
    radius << config.crop_radius;
    out.identity.preprocessing += ";crop=" + radius.str();
  }
  return out;
}

}  // namespace pcl_hfl
