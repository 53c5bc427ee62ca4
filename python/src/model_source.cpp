// SPDX-License-Identifier: BSD-3-Clause
#include "model_source.h"

#include <algorithm>
#include <cmath>

#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/threading.h>

namespace pcl_hfl_python {

pcl_hfl::ModelSource modelSourceFromArgs(const std::string& preset, const py::object& config,
                                         const py::object& weights, bool random_weights, std::uint64_t seed,
                                         std::optional<int> octree_depth, std::optional<bool> normalize,
                                         std::optional<std::string> coordinates, std::optional<double> crop_radius,
                                         const std::string& precision, std::optional<int> threads) {
  using pcl_hfl::InvalidInputError;
  // The checks pcl_hfl_describe makes of its options (tools/tool_common.cpp, validateModelOptions).
  if (crop_radius && !(*crop_radius >= 0.0 && std::isfinite(*crop_radius)))
    throw InvalidInputError("crop_radius must be >= 0");
  if (octree_depth && *octree_depth < 1) throw InvalidInputError("octree_depth must be >= 1");
  if (coordinates && *coordinates != "cartesian" && *coordinates != "cylindrical")
    throw InvalidInputError("coordinates must be cartesian or cylindrical, not '" + *coordinates + "'");
  if (threads && *threads < 0) throw InvalidInputError("threads must be >= 0");
  if (!config.is_none() && preset != pcl_hfl::kDefaultPreset)
    throw InvalidInputError("give a preset or a config file, not both");
  if (random_weights && !weights.is_none()) throw InvalidInputError("random_weights and weights exclude each other");
  pcl_hfl::ModelSource s;
  s.preset = preset;
  if (!config.is_none()) s.config_path = pathArg(config);
  if (!weights.is_none()) s.weights_path = pathArg(weights);
  s.random_weights = random_weights;
  s.seed = seed;
  s.octree_depth = octree_depth;
  s.normalize_points = normalize;
  s.coordinates = coordinates;
  s.crop_radius = crop_radius;
  s.precision = pcl_hfl::parsePrecision(precision);
  if (threads) pcl_hfl::setNumThreads(*threads);
  return s;
}

pcl_hfl::ModelSource modelSourceFromDict(const py::dict& k) {
  static const char* const kKeys[] = {"preset",    "config",      "weights",     "random_weights",
                                      "seed",      "octree_depth", "normalize",  "coordinates",
                                      "crop_radius", "precision",  "threads"};
  for (const auto& item : k) {
    const std::string key = py::str(item.first);
    if (std::find(std::begin(kKeys), std::end(kKeys), key) == std::end(kKeys))
      throw pcl_hfl::InvalidInputError("unknown model option '" + key + "'");
  }
  auto get = [&k](const char* key, py::object fallback) {
    return k.contains(key) ? py::reinterpret_borrow<py::object>(k[key]) : fallback;
  };
  return modelSourceFromArgs(
      get("preset", py::str(pcl_hfl::kDefaultPreset)).cast<std::string>(), get("config", py::none()),
      get("weights", py::none()), get("random_weights", py::bool_(false)).cast<bool>(),
      get("seed", py::int_(0)).cast<std::uint64_t>(), get("octree_depth", py::none()).cast<std::optional<int>>(),
      get("normalize", py::none()).cast<std::optional<bool>>(),
      get("coordinates", py::none()).cast<std::optional<std::string>>(),
      get("crop_radius", py::none()).cast<std::optional<double>>(),
      get("precision", py::str("fp32")).cast<std::string>(), get("threads", py::none()).cast<std::optional<int>>());
}

py::dict modelSourceDict(const pcl_hfl::ModelSource& s) {
  py::dict d;
  if (s.config_path.empty()) d["preset"] = s.preset;
  else d["config"] = s.config_path;
  if (!s.weights_path.empty()) d["weights"] = s.weights_path;
  if (s.random_weights) {
    d["random_weights"] = true;
    d["seed"] = s.seed;
  }
  if (s.octree_depth) d["octree_depth"] = *s.octree_depth;
  if (s.normalize_points) d["normalize"] = *s.normalize_points;
  if (s.coordinates) d["coordinates"] = *s.coordinates;
  if (s.crop_radius) d["crop_radius"] = *s.crop_radius;
  d["precision"] = pcl_hfl::toString(s.precision);
  return d;
}

}  // namespace pcl_hfl_python
