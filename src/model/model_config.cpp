// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/model/model_config.h>

#include <algorithm>
#include <cmath>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include <pcl_hfl/data_files.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/limits.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

struct Field {
  std::string origin, key, value;
  [[noreturn]] void fail(const std::string& why) const {
    throw ModelError(origin + ": key '" + io::clipped(key) + "' = '" + io::clipped(value) + "': " + why);
  }
  int toInt() const {
    try {
      std::size_t used = 0;
      const int v = std::stoi(value, &used);
      if (used == value.size()) return v;
    } catch (const std::exception&) {
    }
    fail("not an integer");
  }
  double toDouble() const {
    try {
      std::size_t used = 0;
      const double v = std::stod(value, &used);
      if (used == value.size()) return v;
    } catch (const std::exception&) {
    }
    fail("not a number");
  }
  // configparser's getboolean vocabulary, since the official files are read with it.
  bool toBool() const {
    const std::string v = lower(value);
    if (v == "1" || v == "yes" || v == "true" || v == "on") return true;
    if (v == "0" || v == "no" || v == "false" || v == "off") return false;
    fail("not a boolean");
  }
  std::vector<int> toIntList() const {
    std::vector<int> out;
    std::stringstream ss(value);
    std::string item;
    while (std::getline(ss, item, ',')) out.push_back(Field{origin, key, trim(item)}.toInt());
    if (out.empty()) fail("empty list");
    return out;
  }
  bool isNone() const { return lower(value) == "none" || value.empty(); }
};

using Setter = std::function<void(ModelConfig&, const Field&)>;

// Keys are matched case-insensitively, as configparser does.
const std::map<std::string, Setter>& modelKeys() {
  static const std::map<std::string, Setter> keys = {
      {"model", [](ModelConfig& c, const Field& f) { c.model = f.value; }},
      {"channels", [](ModelConfig& c, const Field& f) { c.channels = f.toIntList(); }},
      {"num_blocks", [](ModelConfig& c, const Field& f) { c.num_blocks = f.toIntList(); }},
      {"num_heads", [](ModelConfig& c, const Field& f) { c.num_heads = f.toIntList(); }},
      {"num_pyramid_levels", [](ModelConfig& c, const Field& f) { c.num_pyramid_levels = f.toInt(); }},
      {"num_octf_levels", [](ModelConfig& c, const Field& f) { c.num_octf_levels = f.toInt(); }},
      {"ct_size", [](ModelConfig& c, const Field& f) { c.ct_size = f.toInt(); }},
      {"ct_propagation", [](ModelConfig& c, const Field& f) { c.ct_propagation = f.toBool(); }},
      {"adape_mode", [](ModelConfig& c, const Field& f) { c.adape_mode = f.isNone() ? "" : f.value; }},
      {"patch_size", [](ModelConfig& c, const Field& f) { c.patch_size = f.toInt(); }},
      {"dilation", [](ModelConfig& c, const Field& f) { c.dilation = f.toInt(); }},
      {"input_features", [](ModelConfig& c, const Field& f) { c.input_features = f.value; }},
      {"downsample_input_embeddings",
       [](ModelConfig& c, const Field& f) { c.downsample_input_embeddings = f.toBool(); }},
      {"num_input_downsamples", [](ModelConfig& c, const Field& f) { c.num_input_downsamples = f.toInt(); }},
      {"disable_rpe", [](ModelConfig& c, const Field& f) { c.disable_rpe = f.toBool(); }},
      {"grad_checkpoint", [](ModelConfig& c, const Field& f) { c.grad_checkpoint = f.toBool(); }},
      {"conv_norm", [](ModelConfig& c, const Field& f) { c.conv_norm = f.value; }},
      {"drop_path", [](ModelConfig& c, const Field& f) { c.drop_path = f.toDouble(); }},
      {"feature_size", [](ModelConfig& c, const Field& f) { c.feature_size = f.toInt(); }},
      {"output_dim", [](ModelConfig& c, const Field& f) { c.output_dim = f.toInt(); }},
      {"pooling", [](ModelConfig& c, const Field& f) { c.pooling = f.value; }},
      {"k_pooled_tokens", [](ModelConfig& c, const Field& f) { c.k_pooled_tokens = f.toIntList(); }},
      {"normalize_embeddings", [](ModelConfig& c, const Field& f) { c.normalize_embeddings = f.toBool(); }},
  };
  return keys;
}

// Inference settings; accepted in [INFERENCE] and, for convenience, in [MODEL].
const std::map<std::string, Setter>& inferenceKeys() {
  static const std::map<std::string, Setter> keys = {
      {"coordinates", [](ModelConfig& c, const Field& f) { c.coordinates = lower(f.value); }},
      {"octree_depth", [](ModelConfig& c, const Field& f) { c.octree_depth = f.toInt(); }},
      {"normalize_points", [](ModelConfig& c, const Field& f) { c.normalize_points = f.toBool(); }},
      {"val_batch_size", [](ModelConfig& c, const Field& f) { c.val_batch_size = f.toInt(); }},
      {"crop_radius", [](ModelConfig& c, const Field& f) { c.crop_radius = f.toDouble(); }},
      {"yaw_alignment", [](ModelConfig& c, const Field& f) { c.yaw_alignment = lower(f.value); }},
      {"normalize_centre", [](ModelConfig& c, const Field& f) { c.normalize_centre = lower(f.value); }},
      {"height_band", [](ModelConfig& c, const Field& f) { c.height_band = f.toDouble(); }},
      // The weights a shipped model comes with, relative to the config's folder (the default model).
      {"weights", [](ModelConfig& c, const Field& f) { c.weights_path = f.value; }},
  };
  return keys;
}

}  // namespace

ModelConfig ModelConfig::fromString(const std::string& text, const std::string& origin) {
  ModelConfig cfg;
  std::istringstream in(text);
  std::string line, section;
  std::set<std::string> seen;
  int line_no = 0;
  bool any_model_section = false;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#' || t[0] == ';') continue;
    const std::string where = origin + ":" + std::to_string(line_no);
    if (t.front() == '[') {
      if (t.back() != ']') throw ModelError(where + ": malformed section header '" + io::clipped(t) + "'");
      section = lower(trim(t.substr(1, t.size() - 2)));
      if (section != "model" && section != "inference")
        throw ModelError(where + ": unknown section [" + io::clipped(section) + "] (expected [MODEL] or [INFERENCE])");
      any_model_section = any_model_section || section == "model";
      continue;
    }
    const auto eq = t.find_first_of("=:");
    if (eq == std::string::npos) throw ModelError(where + ": expected key=value, got '" + io::clipped(t) + "'");
    if (section.empty()) throw ModelError(where + ": key outside a [MODEL] or [INFERENCE] section");
    const std::string key = lower(trim(t.substr(0, eq)));
    const Field field{where, key, trim(t.substr(eq + 1))};
    if (!seen.insert(key).second) throw ModelError(where + ": duplicate key '" + io::clipped(key) + "'");
    if (auto it = inferenceKeys().find(key); it != inferenceKeys().end()) {
      it->second(cfg, field);
    } else if (auto it2 = modelKeys().find(key); it2 != modelKeys().end() && section == "model") {
      it2->second(cfg, field);
    } else {
      throw ModelError(where + ": unknown key '" + io::clipped(key) + "' in [" + section + "]");
    }
  }
  if (!any_model_section) throw ModelError(origin + ": no [MODEL] section");
  if (!cfg.weights_path.empty() && std::filesystem::path(cfg.weights_path).is_relative())
    cfg.weights_path = (std::filesystem::path(origin).parent_path() / cfg.weights_path).lexically_normal().string();
  if (!seen.count("octree_depth") && !seen.count("normalize_points")) {
    // An official [MODEL]-only config: the evaluation settings of its dataset come from the preset of the same
    // model name; a name that names no dataset leaves them unknown (preprocessing() then refuses).
    cfg.inference_known = false;
    static thread_local bool searching = false;  // a preset without settings must not search the presets again
    struct Guard {
      bool was;
      Guard() : was(searching) { searching = true; }
      ~Guard() { searching = was; }
    } guard;
    for (const auto& name : guard.was ? std::vector<std::string>() : pcl_hfl::presetNames()) {
      const std::string path = findModelFile(name + ".cfg");
      if (path == origin) continue;
      const ModelConfig preset = fromFile(path);
      // Presets that come with weights are ours (the default and cross-view models, trained on simulated data):
      // they name no official dataset.
      if (!preset.weights_path.empty() || lower(preset.model) != lower(cfg.model)) continue;
      cfg.octree_depth = preset.octree_depth;
      cfg.normalize_points = preset.normalize_points;
      cfg.val_batch_size = preset.val_batch_size;
      cfg.inference_known = true;
      cfg.inference_origin = "the '" + name + "' preset, the official evaluation settings of " + cfg.model;
      break;
    }
  } else {
    cfg.inference_origin = origin;
  }
  cfg.validate();
  return cfg;
}

ModelConfig ModelConfig::fromFile(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw IOError("cannot read model config '" + path + "'");
  std::stringstream ss;
  ss << f.rdbuf();
  if (f.bad()) throw IOError("error reading model config '" + path + "'");
  return fromString(ss.str(), path);
}

ModelConfig ModelConfig::preset(const std::string& name) {
  if (const char* env = std::getenv("PCL_HFL_DEFAULT_MODEL"); name == kDefaultPreset && env && *env)
    return fromFile(env);
  const std::string path = findModelFile(name + ".cfg");
  if (!path.empty()) return fromFile(path);
  if (name == kDefaultPreset)
    throw ModelError("the default model is not installed (no models/default.cfg): give a model (--preset or "
                     "--model-config with --weights FILE), or --preset NAME --random-weights for pipeline tests");
  std::string known;
  for (const auto& n : pcl_hfl::presetNames()) known += (known.empty() ? "" : ", ") + n;
  throw ModelError("unknown model preset '" + io::clipped(name) + "' (known: " + (known.empty() ? "none found" : known) + ")");
}

std::vector<std::string> ModelConfig::presetNames() { return pcl_hfl::presetNames(); }

PreprocessingOptions ModelConfig::preprocessing() const {
  if (!inference_known)
    throw ModelError("model '" + io::clipped(model) + "' has no [INFERENCE] settings and names no dataset: give "
                     "--normalize or --no-normalize (and --octree-depth N unless 7; docs/pipeline.md)");
  PreprocessingOptions p;
  p.normalize = normalize_points;
  p.coordinates = parseCoordinateSystem(coordinates);
  p.crop_radius = crop_radius;
  p.height_band = height_band;
  p.yaw_alignment = parseYawAlignment(yaw_alignment);
  p.normalization_centre = parseNormalizationCentre(normalize_centre);
  return p;
}

void ModelConfig::validate() const {
  auto bad = [](const std::string& key, const std::string& why) {
    throw ModelError("model config: " + key + ": " + why);
  };
  // The official model factory takes any name containing "hotformerloc" (the released configs say
  // HOTFormerLoc-CSWildPlaces, -WildPlaces, -Oxford, -CSCampus3D).
  if (lower(model).find("hotformerloc") == std::string::npos)
    bad("model", "'" + io::clipped(model) + "' is not supported (only HOTFormerLoc models)");
  if (num_octf_levels != 1) bad("num_octf_levels", "only 1 is supported");
  if (channels.size() != 2)
    bad("channels", "expected 2 entries (OctFormer width, pyramid width); per-level widths are not supported");
  if (num_blocks.size() != 2) bad("num_blocks", "expected 2 entries");
  if (num_heads.size() != 2) bad("num_heads", "expected 2 entries");
  for (std::size_t i = 0; i < 2; ++i) {
    if (channels[i] <= 0 || num_blocks[i] <= 0 || num_heads[i] <= 0)
      bad("channels/num_blocks/num_heads", "entries must be positive");
    if (channels[i] % num_heads[i] != 0) bad("num_heads", "channels must be divisible by the head count");
  }
  if (channels[0] % 4 != 0) bad("channels", "the OctFormer width must be divisible by 4 (stem ladder C/4, C/2, C)");
  if (num_pyramid_levels < 1) bad("num_pyramid_levels", "must be >= 1");
  if (ct_size != 1) bad("ct_size", "only 1 relay token per window is supported");
  if (ct_propagation) bad("ct_propagation", "True is not supported");
  if (!adape_mode.empty() && adape_mode != "cov") bad("ADaPE_mode", "'" + io::clipped(adape_mode) + "' (supported: cov, None)");
  if (patch_size < 1) bad("patch_size", "must be >= 1");
  if (dilation < 1) bad("dilation", "must be >= 1");
  if (input_features != "P") bad("input_features", "'" + io::clipped(input_features) + "' (only P is supported)");
  if (!downsample_input_embeddings || num_input_downsamples != 2)
    bad("downsample_input_embeddings", "only True with num_input_downsamples=2 is supported");
  if (disable_rpe) bad("disable_RPE", "True is not supported");
  if (conv_norm != "layernorm") bad("conv_norm", "'" + io::clipped(conv_norm) + "' (only layernorm is supported)");
  if (pooling != "PyramidAttnPoolMixer") bad("pooling", "'" + io::clipped(pooling) + "' (only PyramidAttnPoolMixer)");
  if (feature_size != channels[1]) bad("feature_size", "must equal the pyramid width channels[1]");
  if (static_cast<int>(k_pooled_tokens.size()) != num_pyramid_levels)
    bad("k_pooled_tokens", "needs one entry per pyramid level");
  long long k_sum = 0;
  for (int k : k_pooled_tokens) {
    if (k < 1) bad("k_pooled_tokens", "entries must be positive");
    k_sum += k;
  }
  if (k_sum % 4 != 0) bad("k_pooled_tokens", "the sum must be divisible by 4 (mixer token reduction)");
  if (output_dim < 1 || static_cast<std::uint32_t>(output_dim) > kMaxDescriptorSize)
    bad("output_dim", "must be in 1.." + std::to_string(kMaxDescriptorSize) + " (the largest descriptor files hold)");
  if (output_dim % (k_sum / 4) != 0)
    bad("output_dim", "must be a multiple of sum(k_pooled_tokens)/4 = " + std::to_string(k_sum / 4));
  if (coordinates != "cartesian" && coordinates != "cylindrical")
    bad("coordinates", "'" + io::clipped(coordinates) + "' (cartesian or cylindrical)");
  if (octree_depth < 1 || octree_depth > 16) bad("octree_depth", "must be in 1..16");
  if (getPyramidDepth(num_pyramid_levels - 1) < 2)
    bad("octree_depth", "too shallow: the coarsest pyramid level would be above depth 2");
  if (val_batch_size < 1) bad("val_batch_size", "must be >= 1");
  if (!(crop_radius >= 0.0) || !std::isfinite(crop_radius)) bad("crop_radius", "must be a finite number >= 0");
  if (!(height_band >= 0.0) || !std::isfinite(height_band)) bad("height_band", "must be a finite number >= 0");
  try {
    (void)parseYawAlignment(yaw_alignment);  // the one list of names
  } catch (const InvalidInputError&) {
    bad("yaw_alignment", "'" + io::clipped(yaw_alignment) + "' (none, principal_axis or centroid)");
  }
  try {
    (void)parseNormalizationCentre(normalize_centre);
  } catch (const InvalidInputError&) {
    bad("normalize_centre", "'" + io::clipped(normalize_centre) + "' (bbox or sensor)");
  }
  if (normalize_centre == "sensor" && !(crop_radius > 0.0))
    bad("normalize_centre", "sensor needs crop_radius > 0 (the crop disc is what fills the unit cube)");
}

}  // namespace pcl_hfl
