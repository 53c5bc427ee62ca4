// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file world.h A simulated place: terrain, object prototypes and their placed instances, unique meshes
 *  (buildings), the trail or street network runs follow, test regions, and how the place changes from day to day.
 *  Everything is a pure function of WorldOptions (see world_generator.h), so a seed names a world. Map frame: metres,
 *  origin at the world's south-west corner, x east, y north, z up. */
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/terrain.h>
#include <pcl_hfl/simulation/triangle_mesh.h>

namespace pcl_hfl {
namespace simulation {

enum class WorldKind { kForest, kUrban };
std::string toString(WorldKind kind);
/** "forest" or "urban". \throws InvalidInputError otherwise. */
WorldKind parseWorldKind(const std::string& name);

/** Everything that decides a world. Defaults describe a 300 m forest. */
struct WorldOptions {
  WorldKind kind = WorldKind::kForest;
  std::uint64_t seed = 1;
  double size_x = 300.0, size_y = 300.0;  ///< metres
  double terrain_spacing = 1.0;           ///< heightfield node spacing, metres
  double relief = 12.0;                   ///< amplitude of the rolling terrain, metres
  int variants = 6;                       ///< mesh variants per tree species / car model
  // Forest.
  double tree_density = 220.0;   ///< stems per hectare before clearings and trails
  double shrub_density = 350.0;  ///< undergrowth bushes per hectare
  double log_density = 12.0;     ///< fallen logs per hectare
  int gullies = 2;               ///< meandering gullies per km^2 (at least one if > 0)
  int clearings = 3;             ///< clearings per km^2 (at least one if > 0)
  // Urban.
  double block_min = 70.0, block_max = 130.0;  ///< street spacing range, metres
  double street_tree_spacing = 14.0;           ///< metres between street trees where a street has them
  // Changes between days (day 0 is the world as generated; day d applies them cumulatively).
  double fallen_per_day = 0.01;   ///< fraction of trees that fall each day
  double removed_per_day = 0.005; ///< fraction of trees cut (a stump remains)
  double cars_moved = 0.5;        ///< fraction of parking slots re-drawn on each day after day 0
  std::vector<double> foliage_by_day = {1.0, 0.85, 0.65, 1.0};  ///< crown extinction factor per day (cycled)
};

enum class ObjectKind : std::uint8_t { kTree, kShrub, kLog, kStump, kPole, kCar };
std::string toString(ObjectKind kind);

/** A mesh shared by many instances (instanced in the ray tracer). */
struct ObjectPrototype {
  std::string name;
  ObjectKind kind = ObjectKind::kTree;
  TriangleMesh mesh;
  float height = 0.0f;        ///< top above the origin
  float radius = 0.0f;        ///< horizontal extent from the origin
  int fallen_prototype = -1;  ///< trees: the prototype of the same tree lying along +x (-1: none)
  int stump_prototype = -1;   ///< trees: what remains when cut
};

/** A placed prototype: rotation about z, uniform scale, translation. Ids stay fixed across days. */
struct ObjectInstance {
  std::uint32_t id = 0;
  std::uint32_t prototype = 0;
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  float yaw = 0.0f;
  float scale = 1.0f;
  /** Object-to-map transform. */
  Eigen::Affine3f transform() const;
};

/** A unique mesh (a building) with its bounds, for region selection. */
struct StaticMesh {
  std::uint32_t id = 0;
  TriangleMesh mesh;
  Eigen::AlignedBox3f bounds;
};

/** A polyline on the ground (trail, street centre line) that runs can follow. */
struct Path {
  std::string name;
  std::vector<Eigen::Vector2d> points;
  bool closed = false;
  /** Length along the polyline (including the closing segment when closed). */
  double length() const;
  /** The point at arc length \p s (wrapped when closed, clamped otherwise). */
  Eigen::Vector2d pointAt(double s) const;
};

/** A parking place whose car may change from day to day. */
struct ParkingSlot {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  float yaw = 0.0f;
};

enum class ChangeKind : std::uint8_t { kFallen, kRemoved, kCarMoved, kCarArrived, kCarLeft };
std::string toString(ChangeKind kind);

struct Change {
  std::uint32_t object = 0;
  ChangeKind kind = ChangeKind::kFallen;
};

/** The world as scanned on one day. */
struct WorldState {
  int day = 0;
  float foliage_factor = 1.0f;
  std::vector<ObjectInstance> instances;
  std::vector<Change> changes;  ///< differences from day 0
};

class World {
 public:
  using Ptr = std::shared_ptr<World>;
  using ConstPtr = std::shared_ptr<const World>;

  explicit World(const WorldOptions& params);

  const WorldOptions& getOptions() const { return params_; }
  Eigen::AlignedBox2d getBounds() const;
  Terrain& terrain() { return terrain_; }
  const Terrain& getTerrain() const { return terrain_; }
  std::vector<ObjectPrototype>& prototypes() { return prototypes_; }
  const std::vector<ObjectPrototype>& getPrototypes() const { return prototypes_; }
  std::vector<ObjectInstance>& instances() { return instances_; }
  /** Day-0 instances except cars (those come from the parking slots). */
  const std::vector<ObjectInstance>& getInstances() const { return instances_; }
  std::vector<StaticMesh>& staticMeshes() { return static_meshes_; }
  const std::vector<StaticMesh>& getStaticMeshes() const { return static_meshes_; }
  std::vector<Path>& paths() { return paths_; }
  const std::vector<Path>& getPaths() const { return paths_; }
  std::vector<ParkingSlot>& parkingSlots() { return parking_slots_; }
  const std::vector<ParkingSlot>& getParkingSlots() const { return parking_slots_; }
  std::vector<Eigen::AlignedBox2d>& testRegions() { return test_regions_; }
  /** Areas whose submaps the benchmark keeps for testing (as the Wild-Places test regions). */
  const std::vector<Eigen::AlignedBox2d>& getTestRegions() const { return test_regions_; }
  /** Prototype indices of the car models (parking slots draw from these). */
  std::vector<std::uint32_t>& carPrototypes() { return car_prototypes_; }

  /** The world on \p day (>= 0): trees fallen or cut, cars moved, foliage factor. */
  WorldState getState(int day) const;
  /** Map-frame bounds of an instance. */
  Eigen::AlignedBox3f instanceBounds(const ObjectInstance& instance) const;
  /** Highest surface (terrain or object top) near (x, y), from a 10 m grid computed by updateSurfaceTop(). */
  double getSurfaceTop(double x, double y) const;
  /** Recomputes the surface-top grid (call after placing objects). */
  void updateSurfaceTop();

 private:
  WorldOptions params_;
  Terrain terrain_;
  std::vector<ObjectPrototype> prototypes_;
  std::vector<ObjectInstance> instances_;
  std::vector<StaticMesh> static_meshes_;
  std::vector<Path> paths_;
  std::vector<ParkingSlot> parking_slots_;
  std::vector<Eigen::AlignedBox2d> test_regions_;
  std::vector<std::uint32_t> car_prototypes_;
  std::vector<float> surface_top_;
  int top_nx_ = 0, top_ny_ = 0;
};

}  // namespace simulation
}  // namespace pcl_hfl
