// SPDX-License-Identifier: BSD-3-Clause
// Forest worlds: rolling terrain with gullies, a trail loop with cross trails, clearings, mixed species in patches,
// saplings, undergrowth and fallen logs.
#include <algorithm>
#include <cmath>
#include <limits>

#include <pcl_hfl/simulation/random.h>

#include "simulation/generators.h"
#include "simulation/prototypes.h"

namespace pcl_hfl {
namespace simulation {
namespace detail {

namespace {
constexpr double kTwoPi = 6.283185307179586;
constexpr double kTrailHalfWidth = 1.2;
enum : std::uint64_t {
  kKeyForest = 1001, kKeyTerrain, kKeyGully, kKeyClearing, kKeyTrail, kKeyPrototypes, kKeyTrees, kKeySaplings,
  kKeyShrubs, kKeyLogs, kKeySpecies
};

struct Clearing {
  Eigen::Vector2d centre;
  double radius;
};

/** A meandering line entering from one edge and wandering across the world. */
std::vector<Eigen::Vector2d> gullyLine(Random& rng, double sx, double sy) {
  const int edge = static_cast<int>(rng.below(4));
  const double u = rng.uniform(0.15, 0.85);
  Eigen::Vector2d p = edge == 0 ? Eigen::Vector2d(u * sx, 0) : edge == 1 ? Eigen::Vector2d(sx, u * sy)
                    : edge == 2 ? Eigen::Vector2d(u * sx, sy) : Eigen::Vector2d(0, u * sy);
  double heading = kTwoPi / 4 * (edge + 1) + rng.uniform(-0.4, 0.4);  // inward
  std::vector<Eigen::Vector2d> line{p};
  const int steps = static_cast<int>(2.5 * (sx + sy) / 5.0);
  for (int k = 0; k < steps; ++k) {
    heading += rng.uniform(-0.25, 0.25);
    p += 5.0 * Eigen::Vector2d(std::cos(heading), std::sin(heading));
    line.push_back(p);
    if (p.x() < -20 || p.y() < -20 || p.x() > sx + 20 || p.y() > sy + 20) break;
  }
  return line;
}

/** True when a footprint of radius \p r around (x, y) touches a trail. */
bool nearTrail(const Terrain& t, double x, double y, double r) {
  const double d = r + 0.8;
  const double offsets[5][2] = {{0, 0}, {d, 0}, {-d, 0}, {0, d}, {0, -d}};
  for (const auto& o : offsets)
    if (t.getSurface(x + o[0], y + o[1]) == Material::kTrail) return true;
  return false;
}

bool inClearing(const std::vector<Clearing>& clearings, double x, double y, double margin) {
  for (const auto& c : clearings)
    if ((Eigen::Vector2d(x, y) - c.centre).norm() < c.radius + margin) return true;
  return false;
}
}  // namespace

void furnishForest(World& world) {
  const WorldOptions& p = world.getOptions();
  Terrain& terrain = world.terrain();
  const double sx = terrain.getSizeX(), sy = terrain.getSizeY(), area_km2 = sx * sy / 1e6;
  shapeTerrain(world, p.relief, kKeyTerrain);

  // Gullies carved into the heightfield.
  Random gully_rng(p.seed, kKeyGully);
  const int gullies = p.gullies > 0 ? std::max(1, static_cast<int>(std::lround(p.gullies * area_km2))) : 0;
  std::vector<float> dist;
  for (int g = 0; g < gullies; ++g) {
    const auto line = gullyLine(gully_rng, sx, sy);
    const double depth = gully_rng.uniform(2.0, 5.0), width = gully_rng.uniform(6.0, 12.0);
    dist.assign(static_cast<std::size_t>(terrain.getNodesX()) * terrain.getNodesY(),
                std::numeric_limits<float>::infinity());
    nodeDistances(terrain, line, width, dist);
    for (int j = 0; j < terrain.getNodesY(); ++j)
      for (int i = 0; i < terrain.getNodesX(); ++i) {
        const double d = dist[static_cast<std::size_t>(j) * terrain.getNodesX() + i];
        if (d >= width) continue;
        const double f = 1.0 - (d / width) * (d / width);
        terrain.setNodeHeight(i, j, static_cast<float>(terrain.getNodeHeight(i, j) - depth * f * f));
      }
  }

  // Clearings.
  Random clear_rng(p.seed, kKeyClearing);
  std::vector<Clearing> clearings;
  const int n_clear = p.clearings > 0 ? std::max(1, static_cast<int>(std::lround(p.clearings * area_km2))) : 0;
  for (int c = 0; c < n_clear; ++c)
    clearings.push_back({Eigen::Vector2d(clear_rng.uniform(0.1, 0.9) * sx, clear_rng.uniform(0.1, 0.9) * sy),
                         clear_rng.uniform(12.0, 35.0)});

  // Trails: a wobbly loop round the centre and cross trails between points of the loop.
  Random trail_rng(p.seed, kKeyTrail);
  const Eigen::Vector2d centre(sx / 2, sy / 2);
  const double radius = 0.36 * std::min(sx, sy);
  const std::uint64_t loop_key = trail_rng.next();
  Path loop;
  loop.name = "loop";
  loop.closed = true;
  const int n_loop = std::max(64, static_cast<int>(kTwoPi * radius / 2.0));
  for (int k = 0; k < n_loop; ++k) {
    const double a = kTwoPi * k / n_loop;
    const double r = radius * (1.0 + 0.2 * fractalNoise(loop_key, 2.0 + 1.3 * std::cos(a), 2.0 + 1.3 * std::sin(a), 3));
    loop.points.push_back(centre + r * Eigen::Vector2d(std::cos(a), std::sin(a)));
  }
  world.paths().push_back(loop);
  const int chords = std::max(1, static_cast<int>(std::lround(2.0 * std::sqrt(area_km2))));
  for (int c = 0; c < chords; ++c) {
    const double a0 = kTwoPi * (static_cast<double>(c) / chords / 2 + trail_rng.uniform(0.0, 0.08));
    const double a1 = a0 + kTwoPi / 2 + trail_rng.uniform(-0.5, 0.5);
    const Eigen::Vector2d from = loop.points[static_cast<std::size_t>(std::lround(a0 / kTwoPi * n_loop)) % n_loop];
    const Eigen::Vector2d to = loop.points[static_cast<std::size_t>(std::lround(a1 / kTwoPi * n_loop)) % n_loop];
    const double len = (to - from).norm();
    const Eigen::Vector2d dir = (to - from) / len, normal(-dir.y(), dir.x());
    const std::uint64_t key = trail_rng.next();
    Path chord;
    chord.name = "cross_" + std::to_string(c);
    const int n = std::max(2, static_cast<int>(len / 2.0));
    for (int k = 0; k <= n; ++k) {
      const double s = len * k / n;
      const double offset = 0.15 * len * fractalNoise(key, 3.0 * s / len, 0.5, 2) * std::sin(kTwoPi / 2 * s / len);
      chord.points.push_back(from + s * dir + offset * normal);
    }
    world.paths().push_back(chord);
  }
  for (const auto& path : world.getPaths()) {
    auto pts = path.points;
    if (path.closed) pts.push_back(pts.front());
    terrain.paintPolyline(pts, kTrailHalfWidth, Material::kTrail);
  }

  // Prototypes.
  const std::uint64_t proto_seed = hashKeys(p.seed, kKeyPrototypes);
  const auto euc = addTreePrototypes(world, Species::kEucalypt, p.variants, proto_seed);
  const auto pine = addTreePrototypes(world, Species::kPine, p.variants, proto_seed);
  const auto broad = addTreePrototypes(world, Species::kBroadleaf, p.variants, proto_seed);
  const auto sapling = addTreePrototypes(world, Species::kSapling, p.variants, proto_seed);
  const auto shrubs = addShrubPrototypes(world, p.variants, proto_seed);
  const auto logs = addLogPrototypes(world, p.variants, proto_seed);

  // Species mix of this forest and its patches.
  Random mix(p.seed, kKeySpecies);
  const double w_euc = mix.uniform(0.3, 1.0), w_pine = mix.uniform(0.0, 0.8), w_broad = mix.uniform(0.1, 0.6);
  const std::uint64_t patch_euc = mix.next(), patch_pine = mix.next(), patch_broad = mix.next();
  const std::uint64_t clump = mix.next(), undergrowth = mix.next();

  std::uint32_t next_id = 0;
  auto place = [&](std::uint32_t proto, double x, double y, Random& rng, float scale) {
    ObjectInstance inst;
    inst.id = next_id++;
    inst.prototype = proto;
    inst.position = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y),
                                    static_cast<float>(terrain.getHeight(x, y)));
    inst.yaw = static_cast<float>(rng.uniform(0.0, kTwoPi));
    inst.scale = scale;
    world.instances().push_back(inst);
  };
  // Jittered grid: one candidate per cell of 1/density, thinned by a clumping noise.
  auto scatter = [&](double density, std::uint64_t key, const auto& body) {
    if (density <= 0) return;
    const double cell = std::sqrt(10000.0 / density);
    const int nx = static_cast<int>(sx / cell), ny = static_cast<int>(sy / cell);
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        Random rng(p.seed, key, static_cast<std::uint64_t>(i), static_cast<std::uint64_t>(j));
        const double x = (i + rng.uniform()) * cell, y = (j + rng.uniform()) * cell;
        body(x, y, rng);
      }
  };
  scatter(p.tree_density, kKeyTrees, [&](double x, double y, Random& rng) {
    const double density = 0.6 + 0.5 * fractalNoise(clump, x / 60.0, y / 60.0, 3);
    if (!rng.chance(std::clamp(density, 0.05, 1.0)) || inClearing(clearings, x, y, 2.0) || nearTrail(terrain, x, y, 1.5))
      return;
    const double we = w_euc * (1.2 + fractalNoise(patch_euc, x / 150.0, y / 150.0, 2));
    const double wp = w_pine * (1.2 + fractalNoise(patch_pine, x / 150.0, y / 150.0, 2));
    const double wb = w_broad * (1.2 + fractalNoise(patch_broad, x / 150.0, y / 150.0, 2));
    const double u = rng.uniform(0.0, we + wp + wb);
    const auto& set = u < we ? euc : u < we + wp ? pine : broad;
    place(set[rng.below(static_cast<std::uint32_t>(set.size()))], x, y, rng, static_cast<float>(rng.uniform(0.85, 1.15)));
  });
  scatter(0.35 * p.tree_density, kKeySaplings, [&](double x, double y, Random& rng) {
    if (inClearing(clearings, x, y, 0.0) || nearTrail(terrain, x, y, 1.0)) return;
    place(sapling[rng.below(static_cast<std::uint32_t>(sapling.size()))], x, y, rng,
          static_cast<float>(rng.uniform(0.8, 1.2)));
  });
  scatter(p.shrub_density, kKeyShrubs, [&](double x, double y, Random& rng) {
    const double patch = fractalNoise(undergrowth, x / 40.0, y / 40.0, 3);
    if (!rng.chance(std::clamp(0.5 + patch, 0.0, 1.0)) || nearTrail(terrain, x, y, 1.2)) return;
    if (inClearing(clearings, x, y, -6.0) && !rng.chance(0.3)) return;
    place(shrubs[rng.below(static_cast<std::uint32_t>(shrubs.size()))], x, y, rng,
          static_cast<float>(rng.uniform(0.7, 1.3)));
  });
  scatter(p.log_density, kKeyLogs, [&](double x, double y, Random& rng) {
    const std::uint32_t proto = logs[rng.below(static_cast<std::uint32_t>(logs.size()))];
    const double half = world.getPrototypes()[proto].radius;
    const double yaw = rng.uniform(0.0, kTwoPi);
    for (int k = -2; k <= 2; ++k)
      if (nearTrail(terrain, x + k * half / 2 * std::cos(yaw), y + k * half / 2 * std::sin(yaw), 0.5)) return;
    place(proto, x, y, rng, 1.0f);
    world.instances().back().yaw = static_cast<float>(yaw);
  });

  // Test regions: two squares on the loop, as the Wild-Places test regions sit on the trails.
  const double half = std::max(30.0, 0.1 * std::min(sx, sy));
  for (double f : {0.15, 0.6}) {
    const Eigen::Vector2d c = loop.pointAt(f * loop.length());
    world.testRegions().emplace_back(c - Eigen::Vector2d(half, half), c + Eigen::Vector2d(half, half));
  }
}

}  // namespace detail
}  // namespace simulation
}  // namespace pcl_hfl
