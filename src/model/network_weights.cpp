// SPDX-License-Identifier: BSD-3-Clause
#include "model/network_weights.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace model {
namespace {

std::string shapeString(const std::vector<std::int64_t>& s) {
  std::ostringstream os;
  os << "(";
  for (std::size_t i = 0; i < s.size(); ++i) os << (i ? ", " : "") << s[i];
  os << ")";
  return os.str();
}

/** Uniform and normal draws defined here (not by the standard library's distributions, whose algorithms differ
 *  between implementations), so seeded random weights are the same everywhere. */
class Draws {
 public:
  explicit Draws(std::uint64_t seed) : engine_(seed) {}
  /** U[0, 1) with 53 random bits. */
  double uniform() { return static_cast<double>(engine_() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /** N(0, 1) by Box-Muller, both values of a pair used. */
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform(), u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1)), t = 6.283185307179586 * u2;
    spare_ = r * std::sin(t);
    has_spare_ = true;
    return r * std::cos(t);
  }

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

/** The seed of parameter \p index's own generator (splitmix64 of both): parameters draw independently, so they can
 *  be drawn in parallel and each one's values do not depend on the others'. */
std::uint64_t parameterSeed(std::uint64_t seed, std::size_t index) {
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ULL * (static_cast<std::uint64_t>(index) + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace

NetworkWeights NetworkWeights::fromStateDict(const NetworkStructure& structure, ArrayStateDict state) {
  NetworkWeights w;
  w.params_ = structure.parameters();
  std::unordered_map<std::string, NamedArray*> by_name;
  for (auto& nt : state)
    if (!by_name.emplace(nt.name, &nt).second) throw ModelError("state dict repeats key '" + nt.name + "'");
  std::size_t to_convert = 0;
  for (const auto& p : w.params_) {
    const auto it = by_name.find(p.name);
    if (it == by_name.end()) throw ModelError("state dict lacks key '" + p.name + "'");
    const io::NdArray& a = it->second->array;
    if (a.shape != p.shape)
      throw ModelError("state dict key '" + p.name + "' has shape " + shapeString(a.shape) + ", the model expects " +
                       shapeString(p.shape));
    if (!(a.dtype() == io::ScalarType::kFloat32 && isContiguous(a))) to_convert += static_cast<std::size_t>(p.numel());
  }
  if (by_name.size() != w.params_.size()) {  // every parameter is there: the others are extra
    std::unordered_set<std::string> names;
    for (const auto& p : w.params_) names.insert(p.name);
    for (const auto& nt : state)
      if (!names.count(nt.name)) throw ModelError("state dict has unexpected key '" + nt.name + "'");
  }
  std::shared_ptr<float[]> converted(new float[to_convert > 0 ? to_convert : 1]);
  std::size_t next = 0;
  for (const auto& p : w.params_) {
    const io::NdArray& a = by_name.at(p.name)->array;
    if (a.dtype() == io::ScalarType::kFloat32 && isContiguous(a)) {
      w.values_[p.name] = reinterpret_cast<const float*>(a.storage->data) + a.offset;
      w.owners_.push_back(a.storage);
    } else {
      float* dst = converted.get() + next;
      copyAsFloat32(a, dst, "state dict key '" + p.name + "'");
      w.values_[p.name] = dst;
      next += static_cast<std::size_t>(p.numel());
    }
  }
  w.owners_.push_back(converted);
  return w;
}

NetworkWeights NetworkWeights::random(const NetworkStructure& structure, std::uint64_t seed) {
  NetworkWeights w;
  w.params_ = structure.parameters();
  const std::size_t n_params = w.params_.size();
  std::vector<std::size_t> first(n_params + 1, 0);
  std::vector<std::int64_t> fan_in(n_params, 1);  // a default-initialised bias takes its weight's bound
  for (std::size_t i = 0; i < n_params; ++i) {
    first[i + 1] = first[i] + static_cast<std::size_t>(w.params_[i].numel());
    const auto& p = w.params_[i];
    if (p.init == Init::kDefaultLinear) fan_in[i] = p.shape.size() == 2 ? p.shape[1] : fan_in[i - 1];
  }
  std::shared_ptr<float[]> block(new float[first.back() > 0 ? first.back() : 1]);  // uninitialised: all drawn
  w.owners_.push_back(block);
#pragma omp parallel for schedule(dynamic, 1)
  for (std::size_t i = 0; i < n_params; ++i) {
    const ParameterSpec& p = w.params_[i];
    float* v = block.get() + first[i];
    const std::int64_t n = p.numel();
    Draws draws(parameterSeed(seed, i));
    auto fill = [&](auto draw) {
      for (std::int64_t k = 0; k < n; ++k) v[k] = static_cast<float>(draw());
    };
    switch (p.init) {
      case Init::kZeros: fill([] { return 0.0; }); break;
      case Init::kOnes: fill([] { return 1.0; }); break;
      case Init::kTruncNormal002: fill([&] { return std::min(2.0, std::max(-2.0, 0.02 * draws.normal())); }); break;
      case Init::kNormal: fill([&] { return draws.normal(); }); break;
      case Init::kXavierConv:
      case Init::kXavierDepthwise: {
        // ocnn's Xavier-uniform over (k, Cin, Cout); the depth-wise (27, 1, C) weights: fan_in 27, fan_out 27*C.
        const double k = static_cast<double>(p.shape[0]);
        const double fi = p.init == Init::kXavierConv ? k * p.shape[1] : k;
        const double fo = k * p.shape[2];
        const double a = std::sqrt(3.0) * std::sqrt(2.0 / (fi + fo));
        fill([&] { return draws.uniform(-a, a); });
        break;
      }
      case Init::kDefaultLinear: {
        const double bound = 1.0 / std::sqrt(static_cast<double>(fan_in[i]));
        fill([&] { return draws.uniform(-bound, bound); });
        break;
      }
    }
  }
  for (std::size_t i = 0; i < n_params; ++i) w.values_[w.params_[i].name] = block.get() + first[i];
  return w;
}

const float* NetworkWeights::get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) throw ModelError("the network has no weight '" + name + "'");
  return it->second;
}

ArrayStateDict NetworkWeights::toStateDict() const {
  // One storage per tensor, as torch.save writes a state dict of separate parameters.
  ArrayStateDict sd;
  for (const auto& p : params_) {
    const float* data = get(p.name);
    sd.push_back({p.name, io::NdArray::fromBytes(io::ScalarType::kFloat32, p.shape, data,
                                                 static_cast<std::size_t>(p.numel()) * sizeof(float))});
  }
  return sd;
}

}  // namespace model
}  // namespace pcl_hfl
