// SPDX-License-Identifier: BSD-3-Clause
// Urban worlds: a street grid of irregular blocks, districts from downtown towers to gabled houses and parks, poles,
// street trees and parking slots along the curbs.
#include <algorithm>
#include <cmath>

#include <pcl_hfl/simulation/random.h>

#include "simulation/generators.h"
#include "simulation/prototypes.h"

namespace pcl_hfl {
namespace simulation {
namespace detail {

namespace {
constexpr double kPi = 3.141592653589793;
constexpr double kSidewalk = 3.0;
enum : std::uint64_t { kKeyTerrain = 2001, kKeyStreets, kKeyPrototypes, kKeyBlocks, kKeyFurniture, kKeyDistrict };

struct Street {
  double at;    ///< x of a north-south street, y of an east-west one
  double half;  ///< half width of the carriageway
};

std::vector<Street> streetPositions(Random& rng, double size, double block_min, double block_max) {
  std::vector<Street> s;
  double at = rng.uniform(0.3, 0.6) * block_min;
  int k = 0;
  while (at < size - 0.3 * block_min) {
    s.push_back({at, (k % 3 == 1) ? 7.5 : rng.uniform(4.5, 5.5)});
    at += rng.uniform(block_min, block_max);
    ++k;
  }
  return s;
}

/** Whether position \p along a street lies within \p margin of a crossing street's kerb. */
bool nearCrossing(const std::vector<Street>& crossing, double along, double margin) {
  for (const auto& c : crossing)
    if (std::abs(along - c.at) < c.half + margin) return true;
  return false;
}

enum class District { kDowntown, kCommercial, kResidential, kPark };
}  // namespace

void furnishUrban(World& world) {
  const WorldOptions& p = world.getOptions();
  Terrain& terrain = world.terrain();
  const double sx = terrain.getSizeX(), sy = terrain.getSizeY();
  shapeTerrain(world, 0.3 * p.relief, kKeyTerrain);

  Random street_rng(p.seed, kKeyStreets);
  const auto xs = streetPositions(street_rng, sx, p.block_min, p.block_max);  // north-south streets
  const auto ys = streetPositions(street_rng, sy, p.block_min, p.block_max);  // east-west streets
  for (int pass = 0; pass < 2; ++pass) {  // sidewalks first, carriageways over them
    for (const auto& s : xs)
      terrain.paintPolyline({{s.at, 0.0}, {s.at, sy}}, s.half + (pass ? 0.0 : kSidewalk),
                            pass ? Material::kRoad : Material::kSidewalk);
    for (const auto& s : ys)
      terrain.paintPolyline({{0.0, s.at}, {sx, s.at}}, s.half + (pass ? 0.0 : kSidewalk),
                            pass ? Material::kRoad : Material::kSidewalk);
  }
  for (std::size_t k = 0; k < xs.size(); ++k)
    world.paths().push_back({"street_x" + std::to_string(k), resample({{xs[k].at, 0.0}, {xs[k].at, sy}}, 5.0, false), false});
  for (std::size_t k = 0; k < ys.size(); ++k)
    world.paths().push_back({"street_y" + std::to_string(k), resample({{0.0, ys[k].at}, {sx, ys[k].at}}, 5.0, false), false});

  const std::uint64_t proto_seed = hashKeys(p.seed, kKeyPrototypes);
  const auto broad = addTreePrototypes(world, Species::kBroadleaf, p.variants, proto_seed);
  const auto euc = addTreePrototypes(world, Species::kEucalypt, std::max(1, p.variants / 2), proto_seed);
  const auto shrubs = addShrubPrototypes(world, p.variants, proto_seed);
  const auto poles = addPolePrototypes(world);
  world.carPrototypes() = addCarPrototypes(world, std::max(4, p.variants), proto_seed);

  std::uint32_t next_id = 0;
  auto place = [&](std::uint32_t proto, double x, double y, double yaw, double scale) {
    ObjectInstance inst;
    inst.id = next_id++;
    inst.prototype = proto;
    inst.position = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y),
                                    static_cast<float>(terrain.getHeight(x, y)));
    inst.yaw = static_cast<float>(yaw);
    inst.scale = static_cast<float>(scale);
    world.instances().push_back(inst);
  };
  std::uint32_t next_building = 0;
  auto building = [&](double cx, double cy, double hx, double hy, double height, double roof_rise) {
    double lo = 1e30, hi = -1e30;
    for (int c = 0; c < 4; ++c) {
      const double h = terrain.getHeight(cx + (c & 1 ? hx : -hx), cy + (c & 2 ? hy : -hy));
      lo = std::min(lo, h);
      hi = std::max(hi, h);
    }
    StaticMesh m;
    m.id = next_building++;
    const double base = lo - 0.5, top = hi + height;
    m.mesh.addBox(Eigen::Vector3f(static_cast<float>(cx), static_cast<float>(cy), static_cast<float>((base + top) / 2)),
                  Eigen::Vector3f(static_cast<float>(hx), static_cast<float>(hy), static_cast<float>((top - base) / 2)),
                  0.0f, Material::kWall, roof_rise > 0 ? Material::kWall : Material::kRoof);
    if (roof_rise > 0) {
      const bool along_x = hx >= hy;
      m.mesh.addGable(Eigen::Vector3f(static_cast<float>(cx), static_cast<float>(cy), static_cast<float>(top)),
                      along_x ? Eigen::Vector2f(static_cast<float>(hx) + 0.4f, static_cast<float>(hy) + 0.4f)
                              : Eigen::Vector2f(static_cast<float>(hy) + 0.4f, static_cast<float>(hx) + 0.4f),
                      along_x ? 0.0f : static_cast<float>(kPi / 2), static_cast<float>(roof_rise), Material::kRoof);
    }
    m.bounds = m.mesh.getBounds();
    world.staticMeshes().push_back(std::move(m));
  };

  // Blocks between consecutive streets (and the world edges).
  std::vector<double> bx{0.0}, by{0.0};
  for (const auto& s : xs) { bx.push_back(s.at - s.half - kSidewalk); bx.push_back(s.at + s.half + kSidewalk); }
  for (const auto& s : ys) { by.push_back(s.at - s.half - kSidewalk); by.push_back(s.at + s.half + kSidewalk); }
  bx.push_back(sx);
  by.push_back(sy);
  Random district_rng(p.seed, kKeyDistrict);
  const std::uint64_t district_noise = district_rng.next();
  for (std::size_t bj = 0; bj + 1 < by.size(); bj += 2)
    for (std::size_t bi = 0; bi + 1 < bx.size(); bi += 2) {
      const double x0 = bx[bi] + 1.0, x1 = bx[bi + 1] - 1.0, y0 = by[bj] + 1.0, y1 = by[bj + 1] - 1.0;
      if (x1 - x0 < 20.0 || y1 - y0 < 20.0) continue;
      Random rng(p.seed, kKeyBlocks, bi, bj);
      const double cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
      const double centrality = 1.0 - (Eigen::Vector2d(cx - sx / 2, cy - sy / 2).norm() / (0.5 * std::min(sx, sy)));
      const double score = 1.2 * centrality + 0.5 * fractalNoise(district_noise, cx / 400.0, cy / 400.0, 2);
      const District d = rng.chance(0.1) ? District::kPark
                         : score > 0.75  ? District::kDowntown
                         : score > 0.3   ? District::kCommercial
                                         : District::kResidential;
      if (d == District::kPark) {
        const double area = (x1 - x0) * (y1 - y0) / 10000.0;
        const int trees = static_cast<int>(60 * area), bushes = static_cast<int>(120 * area);
        for (int t = 0; t < trees; ++t) {
          const auto& set = rng.chance(0.5) ? broad : euc;
          place(set[rng.below(static_cast<std::uint32_t>(set.size()))], rng.uniform(x0 + 3, x1 - 3),
                rng.uniform(y0 + 3, y1 - 3), rng.uniform(0, 2 * kPi), rng.uniform(0.8, 1.1));
        }
        for (int s = 0; s < bushes; ++s)
          place(shrubs[rng.below(static_cast<std::uint32_t>(shrubs.size()))], rng.uniform(x0 + 1, x1 - 1),
                rng.uniform(y0 + 1, y1 - 1), rng.uniform(0, 2 * kPi), rng.uniform(0.7, 1.2));
        continue;
      }
      double f_lo, f_hi, d_lo, d_hi, h_lo, h_hi, setback;
      switch (d) {
        case District::kDowntown: f_lo = 20; f_hi = 45; d_lo = 15; d_hi = 35; h_lo = 15; h_hi = 60; setback = 0.0; break;
        case District::kCommercial: f_lo = 15; f_hi = 35; d_lo = 12; d_hi = 25; h_lo = 6; h_hi = 20; setback = 0.5; break;
        default: f_lo = 12; f_hi = 20; d_lo = 8; d_hi = 14; h_lo = 3; h_hi = 7; setback = 4.5; break;
      }
      // Four sides: south and north span the block, west and east fill between them.
      const double depth_ns = std::min(d_hi + setback, (y1 - y0) / 2);
      const double depth_we = std::min(d_hi + setback, (x1 - x0) / 2);
      for (int side = 0; side < 4; ++side) {
        const bool ns = side < 2;
        const double a0 = ns ? x0 : y0 + depth_ns, a1 = ns ? x1 : y1 - depth_ns;
        const double depth_max = ns ? depth_ns : depth_we;
        for (double a = a0; a + f_lo <= a1;) {
          const double f = std::min(rng.uniform(f_lo, f_hi), a1 - a);
          const double depth = std::min(rng.uniform(d_lo, d_hi), depth_max - setback);
          if (rng.chance(0.08) || depth < 4.0) { a += f; continue; }  // an empty lot
          const double gap = d == District::kResidential ? 1.5 : 0.25;
          const double ca = a + f / 2, half_f = f / 2 - gap;
          const double c_depth = setback + depth / 2;
          double cx_b, cy_b, hx, hy;
          switch (side) {
            case 0: cx_b = ca; cy_b = y0 + c_depth; hx = half_f; hy = depth / 2; break;
            case 1: cx_b = ca; cy_b = y1 - c_depth; hx = half_f; hy = depth / 2; break;
            case 2: cx_b = x0 + c_depth; cy_b = ca; hx = depth / 2; hy = half_f; break;
            default: cx_b = x1 - c_depth; cy_b = ca; hx = depth / 2; hy = half_f; break;
          }
          const double height = rng.uniform(h_lo, h_hi);
          const bool gabled = d == District::kResidential && rng.chance(0.6);
          building(cx_b, cy_b, hx, hy, height, gabled ? rng.uniform(1.5, 3.0) : 0.0);
          if (d == District::kDowntown && rng.chance(0.4))  // a tower on a podium
            building(cx_b, cy_b, 0.6 * hx, 0.6 * hy, height + rng.uniform(10, 40), 0.0);
          else if (d == District::kCommercial && rng.chance(0.3))  // an L-shaped extension at the back
            building(cx_b + (side == 2 ? hx : side == 3 ? -hx : 0.5 * hx),
                     cy_b + (side == 0 ? hy : side == 1 ? -hy : 0.5 * hy), 0.5 * hx, 0.5 * hy,
                     0.6 * height, 0.0);
          if (d == District::kResidential && rng.chance(0.35)) {  // front-yard tree
            const double t = setback * 0.5;
            const double tx = side == 2 ? x0 + t : side == 3 ? x1 - t : ca + rng.uniform(-half_f, half_f);
            const double ty = side == 0 ? y0 + t : side == 1 ? y1 - t : ca + rng.uniform(-half_f, half_f);
            place(broad[rng.below(static_cast<std::uint32_t>(broad.size()))], tx, ty, rng.uniform(0, 2 * kPi),
                  rng.uniform(0.6, 0.9));
          }
          a += f;
        }
      }
    }

  // Street furniture and parking along both kerbs of every street.
  Random furniture(p.seed, kKeyFurniture);
  auto furnish = [&](const Street& s, bool north_south, const std::vector<Street>& crossing, double length) {
    const bool trees = furniture.chance(0.5);
    auto at = [&](double along, double offset, double& x, double& y) {
      x = north_south ? s.at + offset : along;
      y = north_south ? along : s.at + offset;
    };
    for (int sign = -1; sign <= 1; sign += 2) {
      double x, y;
      const double towards_road = north_south ? (sign < 0 ? 0.0 : kPi) : (sign < 0 ? kPi / 2 : -kPi / 2);
      for (double a = furniture.uniform(5, 20); a < length; a += furniture.uniform(25, 35)) {
        if (nearCrossing(crossing, a, 3.0)) continue;
        at(a, sign * (s.half + 0.6), x, y);
        place(poles[furniture.chance(0.85) ? 0 : 1], x, y, towards_road, 1.0);
      }
      if (trees)
        for (double a = p.street_tree_spacing / 2; a < length; a += p.street_tree_spacing) {
          if (nearCrossing(crossing, a, 6.0) || furniture.chance(0.15)) continue;
          at(a, sign * (s.half + 1.8), x, y);
          place(broad[furniture.below(static_cast<std::uint32_t>(broad.size()))], x, y, furniture.uniform(0, 2 * kPi),
                furniture.uniform(0.55, 0.8));
        }
      if (s.half > 7.0) continue;  // no parking on the main streets
      for (double a = 4.0; a < length - 4.0; a += 6.0) {
        if (nearCrossing(crossing, a, 10.0)) continue;
        at(a, sign * (s.half - 1.1), x, y);
        ParkingSlot slot;
        slot.position = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 0.0f);
        const double along = north_south ? kPi / 2 : 0.0;
        slot.yaw = static_cast<float>(sign > 0 ? along : along + kPi);  // parked in the direction of traffic
        world.parkingSlots().push_back(slot);
      }
    }
  };
  for (const auto& s : xs) furnish(s, true, ys, sy);
  for (const auto& s : ys) furnish(s, false, xs, sx);

  // Test regions: squares round two intersections.
  const double half = std::max(30.0, 0.1 * std::min(sx, sy));
  if (!xs.empty() && !ys.empty()) {
    const std::size_t a = std::min<std::size_t>(1, xs.size() - 1), b = std::min<std::size_t>(1, ys.size() - 1);
    const std::size_t c = xs.size() >= 3 ? xs.size() - 2 : xs.size() - 1, e = ys.size() >= 3 ? ys.size() - 2 : ys.size() - 1;
    for (const auto& q : {Eigen::Vector2d(xs[a].at, ys[b].at), Eigen::Vector2d(xs[c].at, ys[e].at)}) {
      world.testRegions().emplace_back(q - Eigen::Vector2d(half, half), q + Eigen::Vector2d(half, half));
      if (a == c && b == e) break;
    }
  }
}

}  // namespace detail
}  // namespace simulation
}  // namespace pcl_hfl
