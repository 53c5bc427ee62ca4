// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/random.h>

#include <cmath>

namespace pcl_hfl {
namespace simulation {

namespace {
double latticeValue(std::uint64_t seed, std::int64_t i, std::int64_t j) {
  const std::uint64_t h = hashKeys(seed, static_cast<std::uint64_t>(i), static_cast<std::uint64_t>(j));
  return static_cast<double>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}
double smoothstep(double t) { return t * t * (3.0 - 2.0 * t); }
}  // namespace

double valueNoise(std::uint64_t seed, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto i = static_cast<std::int64_t>(fx), j = static_cast<std::int64_t>(fy);
  const double tx = smoothstep(x - fx), ty = smoothstep(y - fy);
  const double a = latticeValue(seed, i, j), b = latticeValue(seed, i + 1, j);
  const double c = latticeValue(seed, i, j + 1), d = latticeValue(seed, i + 1, j + 1);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

double fractalNoise(std::uint64_t seed, double x, double y, int octaves) {
  double sum = 0.0, amplitude = 1.0, norm = 0.0, frequency = 1.0;
  for (int o = 0; o < octaves; ++o) {
    sum += amplitude * valueNoise(mix64(seed + static_cast<std::uint64_t>(o)), x * frequency, y * frequency);
    norm += amplitude;
    amplitude *= 0.5;
    frequency *= 2.0;
  }
  return sum / norm;
}

}  // namespace simulation
}  // namespace pcl_hfl
