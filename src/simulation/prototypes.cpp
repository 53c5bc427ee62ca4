// SPDX-License-Identifier: BSD-3-Clause
#include "simulation/prototypes.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <pcl_hfl/simulation/random.h>

namespace pcl_hfl {
namespace simulation {
namespace detail {

namespace {
constexpr float kPi = 3.14159265358979f;
enum : std::uint64_t { kKeyTree = 11, kKeyShrub, kKeyLog, kKeyCar };

std::uint32_t push(World& world, ObjectPrototype proto) {
  const Eigen::AlignedBox3f b = proto.mesh.getBounds();
  proto.height = b.max().z();
  proto.radius = std::max({b.max().x(), -b.min().x(), b.max().y(), -b.min().y()});
  world.prototypes().push_back(std::move(proto));
  return static_cast<std::uint32_t>(world.prototypes().size() - 1);
}

/** A trunk as a chain of frusta leaning by a small random walk; returns the top point. */
Eigen::Vector3f addTrunk(TriangleMesh& mesh, Random& rng, float height, float r_base, float r_top, int segments,
                         int sides, float lean) {
  Eigen::Vector3f p = Eigen::Vector3f::Zero();
  p.z() = -0.3f;  // rooted below the surface so slopes never show a gap
  for (int s = 0; s < segments; ++s) {
    const float f0 = static_cast<float>(s) / segments, f1 = static_cast<float>(s + 1) / segments;
    Eigen::Vector3f q = p;
    q.z() = height * f1;
    q.x() += lean * static_cast<float>(rng.uniform(-1, 1));
    q.y() += lean * static_cast<float>(rng.uniform(-1, 1));
    mesh.addFrustum(p, q, r_base + (r_top - r_base) * f0, r_base + (r_top - r_base) * f1, sides, Material::kBark);
    p = q;
  }
  return p;
}

/** A branch from \p from towards azimuth/elevation; returns its tip. */
Eigen::Vector3f addBranch(TriangleMesh& mesh, const Eigen::Vector3f& from, float azimuth, float elevation,
                          float length, float radius) {
  const Eigen::Vector3f dir(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                            std::sin(elevation));
  const Eigen::Vector3f tip = from + length * dir;
  mesh.addFrustum(from, tip, radius, radius * 0.4f, 6, Material::kBark);
  return tip;
}

TriangleMesh standingTree(Species species, Random& rng, float& trunk_radius) {
  TriangleMesh mesh;
  switch (species) {
    case Species::kEucalypt: {
      // Tall, straight, with a clumpy open crown at the ends of upward branches.
      const float h = static_cast<float>(rng.uniform(18, 32));
      trunk_radius = 0.012f * h + static_cast<float>(rng.uniform(0.0, 0.1));
      const Eigen::Vector3f top = addTrunk(mesh, rng, 0.78f * h, trunk_radius, 0.3f * trunk_radius, 5, 10, 0.25f);
      const int branches = 4 + static_cast<int>(rng.below(4));
      for (int b = 0; b < branches; ++b) {
        const float z = h * static_cast<float>(rng.uniform(0.45, 0.72));
        const float az = 2 * kPi * (b + static_cast<float>(rng.uniform(0, 0.7))) / branches;
        const float el = static_cast<float>(rng.uniform(0.6, 1.05));
        const Eigen::Vector3f base(top.x() * z / (0.78f * h), top.y() * z / (0.78f * h), z);
        const Eigen::Vector3f tip = addBranch(mesh, base, az, el, h * static_cast<float>(rng.uniform(0.18, 0.3)),
                                              0.35f * trunk_radius);
        const float rh = static_cast<float>(rng.uniform(2.0, 4.2));
        mesh.addEllipsoid(tip, Eigen::Vector3f(rh, rh * static_cast<float>(rng.uniform(0.8, 1.2)),
                                               rh * static_cast<float>(rng.uniform(0.5, 0.8))),
                          6, 10, Material::kLeaves, &rng, 0.25f);
      }
      const float rt = static_cast<float>(rng.uniform(2.5, 4.5));
      mesh.addEllipsoid(top + Eigen::Vector3f(0, 0, 0.5f), Eigen::Vector3f(rt, rt, 0.7f * rt), 6, 10,
                        Material::kLeaves, &rng, 0.25f);
      break;
    }
    case Species::kPine: {
      // A conical crown from a third of the height, whorls of short branches inside it.
      const float h = static_cast<float>(rng.uniform(12, 26));
      trunk_radius = 0.011f * h + static_cast<float>(rng.uniform(0.0, 0.06));
      addTrunk(mesh, rng, h, trunk_radius, 0.05f, 4, 10, 0.08f);
      const float crown_base = h * static_cast<float>(rng.uniform(0.3, 0.45));
      const float crown_radius = h * static_cast<float>(rng.uniform(0.17, 0.24));
      mesh.addCone(Eigen::Vector3f(0, 0, crown_base), crown_radius, h + 0.6f - crown_base, 12, Material::kNeedles);
      for (float z = crown_base + 0.5f; z < h - 1.5f; z += 1.6f) {
        const float local = crown_radius * (h - z) / (h - crown_base);
        const float phase = static_cast<float>(rng.uniform(0, 2 * kPi));
        for (int b = 0; b < 4; ++b)
          addBranch(mesh, Eigen::Vector3f(0, 0, z), phase + b * kPi / 2, -0.15f, 0.8f * local, 0.05f);
      }
      break;
    }
    case Species::kBroadleaf: {
      // Shorter, a rounded crown on a few main limbs.
      const float h = static_cast<float>(rng.uniform(9, 16));
      trunk_radius = 0.018f * h + static_cast<float>(rng.uniform(0.0, 0.08));
      const Eigen::Vector3f top = addTrunk(mesh, rng, 0.45f * h, trunk_radius, 0.7f * trunk_radius, 2, 10, 0.15f);
      for (int b = 0; b < 3; ++b)
        addBranch(mesh, top, 2 * kPi * b / 3 + static_cast<float>(rng.uniform(0, 1)),
                  static_cast<float>(rng.uniform(0.7, 1.1)), 0.3f * h, 0.5f * trunk_radius);
      const float r = h * static_cast<float>(rng.uniform(0.3, 0.4));
      mesh.addEllipsoid(Eigen::Vector3f(top.x(), top.y(), 0.68f * h),
                        Eigen::Vector3f(r, r * static_cast<float>(rng.uniform(0.85, 1.15)), 0.32f * h), 7, 12,
                        Material::kLeaves, &rng, 0.18f);
      break;
    }
    case Species::kSapling: {
      const float h = static_cast<float>(rng.uniform(2.5, 6.0));
      trunk_radius = static_cast<float>(rng.uniform(0.04, 0.08));
      const Eigen::Vector3f top = addTrunk(mesh, rng, 0.6f * h, trunk_radius, 0.5f * trunk_radius, 2, 6, 0.1f);
      const float r = static_cast<float>(rng.uniform(0.8, 1.6));
      mesh.addEllipsoid(top + Eigen::Vector3f(0, 0, 0.25f * h), Eigen::Vector3f(r, r, 0.45f * h), 5, 8,
                        Material::kLeaves, &rng, 0.25f);
      break;
    }
  }
  return mesh;
}

const char* speciesName(Species s) {
  switch (s) {
    case Species::kEucalypt: return "eucalypt";
    case Species::kPine: return "pine";
    case Species::kBroadleaf: return "broadleaf";
    case Species::kSapling: return "sapling";
  }
  return "tree";
}

/** The standing tree rotated to lie along +x on the ground: bark becomes dead wood, the foliage is gone. */
TriangleMesh fallenTwin(const TriangleMesh& standing, float trunk_radius) {
  TriangleMesh wood;
  const auto& v = standing.getVertices();
  for (std::size_t t = 0; t < standing.size(); ++t) {
    if (isVolume(standing.getMaterials()[t])) continue;
    const auto& tri = standing.getTriangles()[t];
    wood.addTriangle(wood.addVertex(v[tri[0]]), wood.addVertex(v[tri[1]]), wood.addVertex(v[tri[2]]),
                     Material::kDeadWood);
  }
  TriangleMesh lying;
  Eigen::Affine3f t = Eigen::Affine3f::Identity();
  t.translate(Eigen::Vector3f(0, 0, 0.8f * trunk_radius));
  t.rotate(Eigen::AngleAxisf(kPi / 2, Eigen::Vector3f::UnitY()));  // +z -> +x
  lying.append(wood, t);
  return lying;
}
}  // namespace

std::vector<std::uint32_t> addTreePrototypes(World& world, Species species, int variants, std::uint64_t seed) {
  std::vector<std::uint32_t> standing;
  for (int k = 0; k < variants; ++k) {
    Random rng(seed, kKeyTree, static_cast<std::uint64_t>(species), static_cast<std::uint64_t>(k));
    float trunk_radius = 0.1f;
    ObjectPrototype tree;
    tree.name = std::string(speciesName(species)) + "_" + std::to_string(k);
    tree.kind = ObjectKind::kTree;
    tree.mesh = standingTree(species, rng, trunk_radius);

    ObjectPrototype fallen;
    fallen.name = tree.name + "_fallen";
    fallen.kind = ObjectKind::kLog;
    fallen.mesh = fallenTwin(tree.mesh, trunk_radius);
    ObjectPrototype stump;
    stump.name = tree.name + "_stump";
    stump.kind = ObjectKind::kStump;
    stump.mesh.addFrustum(Eigen::Vector3f(0, 0, -0.3f), Eigen::Vector3f(0, 0, static_cast<float>(rng.uniform(0.3, 0.8))),
                          trunk_radius * 1.05f, trunk_radius, 10, Material::kDeadWood);
    tree.fallen_prototype = static_cast<int>(push(world, std::move(fallen)));
    tree.stump_prototype = static_cast<int>(push(world, std::move(stump)));
    standing.push_back(push(world, std::move(tree)));
  }
  return standing;
}

std::vector<std::uint32_t> addShrubPrototypes(World& world, int variants, std::uint64_t seed) {
  std::vector<std::uint32_t> out;
  for (int k = 0; k < variants; ++k) {
    Random rng(seed, kKeyShrub, static_cast<std::uint64_t>(k));
    ObjectPrototype shrub;
    shrub.name = "shrub_" + std::to_string(k);
    shrub.kind = ObjectKind::kShrub;
    const int lobes = 1 + static_cast<int>(rng.below(3));
    for (int l = 0; l < lobes; ++l) {
      const Eigen::Vector3f r(static_cast<float>(rng.uniform(0.5, 1.6)), static_cast<float>(rng.uniform(0.5, 1.6)),
                              static_cast<float>(rng.uniform(0.4, 1.1)));
      const Eigen::Vector3f c(static_cast<float>(rng.uniform(-0.8, 0.8)) * (l > 0),
                              static_cast<float>(rng.uniform(-0.8, 0.8)) * (l > 0), 0.7f * r.z());
      shrub.mesh.addEllipsoid(c, r, 5, 8, Material::kShrub, &rng, 0.3f);
    }
    out.push_back(push(world, std::move(shrub)));
  }
  return out;
}

std::vector<std::uint32_t> addLogPrototypes(World& world, int variants, std::uint64_t seed) {
  std::vector<std::uint32_t> out;
  for (int k = 0; k < variants; ++k) {
    Random rng(seed, kKeyLog, static_cast<std::uint64_t>(k));
    ObjectPrototype log;
    log.name = "log_" + std::to_string(k);
    log.kind = ObjectKind::kLog;
    const float len = static_cast<float>(rng.uniform(3.0, 15.0)), r = static_cast<float>(rng.uniform(0.12, 0.4));
    log.mesh.addFrustum(Eigen::Vector3f(-len / 2, 0, 0.7f * r), Eigen::Vector3f(len / 2, 0, 0.7f * r), r, 0.7f * r, 8,
                        Material::kDeadWood);
    out.push_back(push(world, std::move(log)));
  }
  return out;
}

std::vector<std::uint32_t> addPolePrototypes(World& world) {
  ObjectPrototype lamp;
  lamp.name = "street_lamp";
  lamp.kind = ObjectKind::kPole;
  lamp.mesh.addFrustum(Eigen::Vector3f(0, 0, -0.3f), Eigen::Vector3f(0, 0, 8.0f), 0.13f, 0.08f, 8, Material::kMetal);
  lamp.mesh.addFrustum(Eigen::Vector3f(0, 0, 7.8f), Eigen::Vector3f(2.0f, 0, 8.1f), 0.06f, 0.05f, 6, Material::kMetal);
  lamp.mesh.addBox(Eigen::Vector3f(2.1f, 0, 8.0f), Eigen::Vector3f(0.35f, 0.15f, 0.08f), 0, Material::kMetal,
                   Material::kMetal);
  ObjectPrototype sign;
  sign.name = "sign_post";
  sign.kind = ObjectKind::kPole;
  sign.mesh.addFrustum(Eigen::Vector3f(0, 0, -0.3f), Eigen::Vector3f(0, 0, 2.8f), 0.04f, 0.04f, 6, Material::kMetal);
  sign.mesh.addBox(Eigen::Vector3f(0, 0, 2.5f), Eigen::Vector3f(0.03f, 0.35f, 0.35f), 0, Material::kMetal,
                   Material::kMetal);
  return {push(world, std::move(lamp)), push(world, std::move(sign))};
}

std::vector<std::uint32_t> addCarPrototypes(World& world, int variants, std::uint64_t seed) {
  // length, width, body height, cabin height, cabin length fraction
  const float models[4][5] = {{4.6f, 1.8f, 0.8f, 0.6f, 0.5f},   // sedan
                              {4.0f, 1.75f, 0.8f, 0.7f, 0.6f},  // hatchback
                              {4.8f, 1.9f, 1.0f, 0.75f, 0.6f},  // SUV
                              {5.2f, 2.0f, 1.3f, 0.9f, 0.78f}}; // van
  const char* names[4] = {"sedan", "hatchback", "suv", "van"};
  std::vector<std::uint32_t> out;
  for (int k = 0; k < variants; ++k) {
    Random rng(seed, kKeyCar, static_cast<std::uint64_t>(k));
    const float* m = models[k % 4];
    const float s = static_cast<float>(rng.uniform(0.95, 1.05));
    const float len = m[0] * s, wid = m[1], body = m[2], cabin = m[3], frac = m[4];
    const float clearance = 0.3f, wheel_r = 0.32f;
    ObjectPrototype car;
    car.name = std::string(names[k % 4]) + "_" + std::to_string(k);
    car.kind = ObjectKind::kCar;
    car.mesh.addBox(Eigen::Vector3f(0, 0, clearance + body / 2), Eigen::Vector3f(len / 2, wid / 2, body / 2), 0,
                    Material::kCarBody, Material::kCarBody);
    const float cabin_x = -0.1f * len * (1.0f - frac);
    car.mesh.addBox(Eigen::Vector3f(cabin_x, 0, clearance + body + cabin / 2),
                    Eigen::Vector3f(frac * len / 2, 0.46f * wid, cabin / 2), 0, Material::kGlass, Material::kCarBody);
    for (int w = 0; w < 4; ++w) {
      const float x = (w & 1 ? 0.33f : -0.33f) * len, y = (w & 2 ? 0.5f : -0.5f) * wid;
      car.mesh.addFrustum(Eigen::Vector3f(x, y - 0.12f, wheel_r), Eigen::Vector3f(x, y + 0.12f, wheel_r), wheel_r,
                          wheel_r, 10, Material::kRubber);
    }
    out.push_back(push(world, std::move(car)));
  }
  return out;
}

}  // namespace detail
}  // namespace simulation
}  // namespace pcl_hfl
