// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file embree_scene.h The ray tracer: Intel Embree 3 BVHs over one region of a world on one day. Object
 *  prototypes are built once and placed by instances (a forest of 20,000 trees holds a few dozen tree meshes), each
 *  prototype cut into compact parts (a trunk segment, a crown clump) instanced on their own, so the top-level BVH
 *  bounds geometry tightly instead of by whole trees. Terrain (an Embree grid) and buildings are unique geometry
 *  meshed only over the region, so memory stays bounded for worlds of any size. Embree stays behind this header. */
#include <cstddef>
#include <cstdint>
#include <memory>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/material.h>
#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

struct Ray {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitX();  ///< unit length: t is then a distance
  float tnear = 0.0f;
  float tfar = 1e30f;
};

struct RayHit {
  bool hit = false;
  float t = 0.0f;                                    ///< distance along the ray
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();  ///< unit geometric normal in the map frame (outward)
  Material material = Material::kSoil;
};

/** How rays are handed to Embree: one at a time (rtcIntersect1), in SIMD packets (rtcIntersect8/16) or as a
 *  stream (rtcIntersect1M, which Embree regroups into packets itself). All give the same hits. */
enum class TraversalMode { kSingle, kPacket8, kPacket16, kStream };
const char* toString(TraversalMode mode);
/** "single", "packet8", "packet16" or "stream". \throws InvalidInputError otherwise. */
TraversalMode parseTraversalMode(const std::string& name);

class EmbreeScene {
 public:
  using Ptr = std::shared_ptr<EmbreeScene>;

  struct Statistics {
    std::size_t prototypes = 0;
    std::size_t prototype_parts = 0;      ///< compact pieces the prototypes are cut into (one BVH each)
    std::size_t unique_triangles = 0;     ///< terrain and buildings in the region
    std::size_t instances = 0;            ///< placed objects in the region
    std::size_t part_instances = 0;       ///< Embree instances (one per part of each placed object)
    std::size_t instanced_triangles = 0;  ///< triangles the instances stand for
    double prototype_build_seconds = 0.0;
    double build_seconds = 0.0;  ///< last build(): meshing the region and the top-level BVH
  };

  /** Builds one BVH per prototype of \p world. \p threads: Embree build threads (0 = all cores). */
  explicit EmbreeScene(World::ConstPtr world, int threads = 0);
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  /** Builds the scene of \p state restricted to \p region (terrain cells, buildings and instances overlapping it).
   *  Rays are only valid while they stay inside the region. */
  void build(const WorldState& state, const Eigen::AlignedBox2d& region);
  const Eigen::AlignedBox2d& getRegion() const { return region_; }
  const Statistics& getStatistics() const { return stats_; }
  const World& getWorld() const { return *world_; }

  /** Closest hits of \p n rays (thread-safe; call from several threads at once). \throws InvalidInputError before
   *  the first build(). */
  void intersect(const Ray* rays, RayHit* hits, std::size_t n, TraversalMode mode = TraversalMode::kSingle) const;

 private:
  struct Impl;
  World::ConstPtr world_;
  std::unique_ptr<Impl> impl_;
  Eigen::AlignedBox2d region_;
  Statistics stats_;
};

}  // namespace simulation
}  // namespace pcl_hfl
