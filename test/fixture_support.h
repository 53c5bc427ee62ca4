// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Reading the official-code parity fixtures (../shared/fixtures/hotformerloc/<name>/): fixture.json and the golden
// tensors (torch.save archives of plain dicts), read with the core's own archive reader: no LibTorch.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <stdexcept>
#include <vector>

#include <cstring>

#include <nlohmann/json.hpp>

#include "io/torch_archive.h"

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

/** A golden tensor: its shape and its values in row-major order (any dtype, as double). */
struct Golden {
  std::vector<std::int64_t> shape;
  std::vector<double> values;
  std::int64_t size(std::size_t d) const { return shape.at(d); }
  std::int64_t numel() const { return static_cast<std::int64_t>(values.size()); }
  /** Row r of a 2-D (or more) tensor: its values. */
  std::vector<double> row(std::int64_t r) const {
    const std::int64_t width = numel() / shape.at(0);
    return {values.begin() + r * width, values.begin() + (r + 1) * width};
  }
  template <typename T>
  std::vector<T> as() const {
    return std::vector<T>(values.begin(), values.end());
  }
};

inline double goldenElement(const pcl_hfl::io::NdArray& a, std::int64_t offset) {
  using pcl_hfl::io::ScalarType;
  const char* p = a.storage->data + offset * static_cast<std::int64_t>(pcl_hfl::io::elementSize(a.dtype()));
  auto read = [p](auto v) {
    std::memcpy(&v, p, sizeof(v));
    return static_cast<double>(v);
  };
  switch (a.dtype()) {
    case ScalarType::kFloat32: return read(float{});
    case ScalarType::kFloat64: return read(double{});
    case ScalarType::kInt64: return read(std::int64_t{});
    case ScalarType::kInt32: return read(std::int32_t{});
    case ScalarType::kInt16: return read(std::int16_t{});
    case ScalarType::kInt8: return read(std::int8_t{});
    case ScalarType::kUInt8: return read(std::uint8_t{});
    case ScalarType::kBool: return read(std::uint8_t{});
    default: throw std::runtime_error("golden tensor of an unexpected dtype");
  }
}

/** name -> tensor of golden_<batch>.pt. */
inline std::map<std::string, Golden> loadGolden(const std::string& path) {
  const pcl_hfl::io::PickleValue top = pcl_hfl::io::loadTorchArchive(path);
  std::map<std::string, Golden> out;
  for (const auto& item : top.toDict().items()) {
    if (!item.second.isArray()) continue;
    const pcl_hfl::io::NdArray& a = item.second.toArray();
    Golden g;
    g.shape = a.shape;
    g.values.resize(static_cast<std::size_t>(a.numel()));
    std::vector<std::int64_t> index(a.shape.size(), 0);
    for (std::size_t k = 0; k < g.values.size(); ++k) {
      std::int64_t offset = a.offset;
      for (std::size_t d = 0; d < index.size(); ++d) offset += index[d] * a.strides[d];
      g.values[k] = goldenElement(a, offset);
      for (std::size_t d = index.size(); d-- > 0;) {
        if (++index[d] < a.shape[d]) break;
        index[d] = 0;
      }
    }
    out[item.first.toString()] = std::move(g);
  }
  return out;
}

/** Max |a[i] - b[i]| over n values. */
template <typename A, typename B>
double maxAbsDiff(const A* a, const B* b, std::size_t n) {
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) worst = std::max(worst, std::abs(static_cast<double>(a[i]) - static_cast<double>(b[i])));
  return worst;
}

}  // namespace pcl_hfl_test
