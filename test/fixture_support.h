#pragma once
// Reading the official-code parity fixtures (../shared/fixtures/hotformerloc/<name>/): fixture.json and the golden
// tensors, which are plain dicts that torch::pickle_load reads.
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <torch/serialize.h>

#include "test_support.h"

namespace pcl_hfl_test {

struct Fixture {
  std::string name;
  std::string dir;
  int octree_depth = 0;
  bool normalize_points = false;
  std::string coordinates;
  std::vector<std::string> clouds;
  std::map<std::string, std::vector<int>> batches;  ///< "b1" -> cloud indices in batch order
};

inline const std::vector<std::string>& fixtureNames() {
  static const std::vector<std::string> names = {"tiny-cswp", "tiny-wildplaces", "tiny-oxford"};
  return names;
}

inline Fixture loadFixture(const std::string& name) {
  Fixture f;
  f.name = name;
  f.dir = sharedDir() + "/fixtures/hotformerloc/" + name;
  std::ifstream in(f.dir + "/fixture.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  f.octree_depth = j.at("octree_depth").get<int>();
  f.normalize_points = j.at("normalize_points").get<bool>();
  f.coordinates = j.at("coordinates").get<std::string>();
  f.clouds = j.at("clouds").get<std::vector<std::string>>();
  for (const auto& kv : j.at("batches").items()) f.batches[kv.key()] = kv.value().get<std::vector<int>>();
  return f;
}

/** name -> tensor of golden_<batch>.pt. */
inline std::map<std::string, at::Tensor> loadGolden(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  const c10::IValue value = torch::pickle_load(std::vector<char>(bytes.begin(), bytes.end()));
  std::map<std::string, at::Tensor> out;
  for (const auto& kv : value.toGenericDict()) out[kv.key().toStringRef()] = kv.value().toTensor();
  return out;
}

/** Max |a - b| over two float tensors of the same shape (reshaped to 1-D). */
inline double maxAbsDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a.to(at::kDouble).reshape({-1}) - b.to(at::kDouble).reshape({-1})).abs().max().item<double>();
}

}  // namespace pcl_hfl_test
