// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/world_generator.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/random.h>

#include "simulation/generators.h"

namespace pcl_hfl {
namespace simulation {

namespace detail {

void shapeTerrain(World& world, double relief, std::uint64_t key) {
  Terrain& t = world.terrain();
  Random rng(world.getOptions().seed, key);
  const double tilt_x = rng.uniform(-0.02, 0.02), tilt_y = rng.uniform(-0.02, 0.02);
  const std::uint64_t s1 = rng.next(), s2 = rng.next();
  const double sp = t.getSpacing();
  for (int j = 0; j < t.getNodesY(); ++j)
    for (int i = 0; i < t.getNodesX(); ++i) {
      const double x = i * sp, y = j * sp;
      const double h = relief * fractalNoise(s1, x / 450.0, y / 450.0, 5) +
                       0.25 * relief * fractalNoise(s2, x / 70.0, y / 70.0, 3) + tilt_x * x + tilt_y * y;
      t.setNodeHeight(i, j, static_cast<float>(h));
    }
}

void nodeDistances(const Terrain& terrain, const std::vector<Eigen::Vector2d>& line, double reach,
                   std::vector<float>& distance) {
  const double sp = terrain.getSpacing();
  const int nx = terrain.getNodesX(), ny = terrain.getNodesY();
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    const Eigen::Vector2d a = line[k], ab = line[k + 1] - line[k];
    const double len2 = std::max(ab.squaredNorm(), 1e-12);
    const Eigen::Vector2d lo = a.cwiseMin(line[k + 1]).array() - reach;
    const Eigen::Vector2d hi = a.cwiseMax(line[k + 1]).array() + reach;
    const int i0 = std::max(0, static_cast<int>(std::floor(lo.x() / sp))), i1 = std::min(nx - 1, static_cast<int>(hi.x() / sp));
    const int j0 = std::max(0, static_cast<int>(std::floor(lo.y() / sp))), j1 = std::min(ny - 1, static_cast<int>(hi.y() / sp));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const Eigen::Vector2d p(i * sp, j * sp);
        const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
        float& d = distance[static_cast<std::size_t>(j) * nx + i];
        d = std::min(d, static_cast<float>((a + t * ab - p).norm()));
      }
  }
}

std::vector<Eigen::Vector2d> resample(const std::vector<Eigen::Vector2d>& line, double step, bool closed) {
  Path p;
  p.points = line;
  p.closed = closed;
  const double total = p.length();
  const int n = std::max(1, static_cast<int>(std::round(total / step)));
  std::vector<Eigen::Vector2d> out;
  for (int i = 0; i < n + (closed ? 0 : 1); ++i) out.push_back(p.pointAt(total * i / n));
  return out;
}

}  // namespace detail

World::Ptr generateWorld(const WorldOptions& params) {
  if (!(params.size_x >= 50.0 && params.size_y >= 50.0 && params.size_x <= 20000.0 && params.size_y <= 20000.0))
    throw InvalidInputError("world sizes must lie in [50 m, 20 km]");
  if (!(params.terrain_spacing >= 0.25 && params.terrain_spacing <= 10.0))
    throw InvalidInputError("terrain spacing must lie in [0.25, 10] m");
  if (params.variants < 1 || params.variants > 64) throw InvalidInputError("variants must lie in [1, 64]");
  if (params.tree_density < 0 || params.shrub_density < 0 || params.log_density < 0)
    throw InvalidInputError("densities must not be negative");
  if (!(params.block_min >= 30.0 && params.block_max >= params.block_min))
    throw InvalidInputError("urban blocks need block_min >= 30 m and block_max >= block_min");
  auto world = std::make_shared<World>(params);
  if (params.kind == WorldKind::kForest)
    detail::furnishForest(*world);
  else
    detail::furnishUrban(*world);
  world->updateSurfaceTop();
  return world;
}

}  // namespace simulation
}  // namespace pcl_hfl
