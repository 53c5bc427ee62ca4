// SPDX-License-Identifier: BSD-3-Clause
// Tests of the lidar world simulator: worlds, the Embree scene, scanner models, the lidar mechanism, the written
// layout, determinism (same seed, same bytes, at any thread count) and the error paths.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>
#include <pcl_hfl/simulation/embree_scene.h>
#include <pcl_hfl/simulation/lidar_simulator.h>
#include <pcl_hfl/simulation/platform_motion.h>
#include <pcl_hfl/simulation/random.h>
#include <pcl_hfl/simulation/rosette_pattern.h>
#include <pcl_hfl/simulation/scanner_model.h>
#include <pcl_hfl/simulation/sequence_writer.h>
#include <pcl_hfl/simulation/spinning_pattern.h>
#include <pcl_hfl/simulation/tiled_map_writer.h>
#include <pcl_hfl/simulation/traversal_planner.h>
#include <pcl_hfl/simulation/world_generator.h>
#include <pcl_hfl/simulation/world_reader.h>
#include <pcl_hfl/simulation/world_simulation.h>

#include "test_support.h"

namespace fs = std::filesystem;
using namespace pcl_hfl;
using namespace pcl_hfl::simulation;
using pcl_hfl_test::TempDir;

namespace {

constexpr double kDeg = 3.141592653589793 / 180.0;

/** A world small enough to simulate in a few seconds: a 120 m place, two short runs, a sparse survey. */
SimulationOptions smallConfig(WorldKind kind, std::uint64_t seed) {
  SimulationOptions c = SimulationOptions::preset("tiny", kind, seed);
  c.world.size_x = c.world.size_y = 120.0;
  c.world.variants = 2;
  c.world.block_min = 40.0;
  c.world.block_max = 50.0;
  c.traversal.max_route_length = kind == WorldKind::kForest ? 25.0 : 60.0;
  c.traversal.frame_stride = 20;
  c.aerial.frame_stride = 40;
  c.aerial.line_spacing = 60.0;
  c.aerial.tile_size = 60.0;
  c.realism = false;
  c.threads = 2;
  c.chunk_length = 40.0;
  return c;
}

/** Every regular file below \p dir, relative path -> bytes. */
std::map<std::string, std::string> readTree(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = io::readFile(e.path().string());
  return files;
}

void expectSameTree(const std::string& a, const std::string& b) {
  const auto ta = readTree(a), tb = readTree(b);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) {
    const auto it = tb.find(name);
    ASSERT_NE(it, tb.end()) << name << " missing in the second output";
    EXPECT_TRUE(bytes == it->second) << name << " differs";
  }
}

std::vector<std::uint8_t> readLabels(const std::string& path) {
  const std::string bytes = io::readFile(path);
  return std::vector<std::uint8_t>(bytes.begin(), bytes.end());
}

std::string scanLabels(const std::string& world, const std::string& run, std::size_t scan) {
  char name[16];
  std::snprintf(name, sizeof(name), "%06zu", scan);
  return world + "/truth/scan_labels/" + run + "/" + name + ".labels";
}

/** Distinct elevations (degrees, rounded to 0.01) of one frame's firings. */
std::set<long> elevations(const ScanPattern& pattern) {
  std::vector<Firing> f;
  pattern.generate(0, f);
  std::set<long> e;
  for (const auto& x : f) e.insert(std::lround(std::asin(x.direction.z()) / kDeg * 100.0));
  return e;
}

/** A flat 60 m world holding one instance of one prototype: a metal wall 1 m thick (x), 4 m wide (y), 2 m high. */
World::Ptr boxWorld(float yaw) {
  WorldOptions p;
  p.size_x = p.size_y = 60.0;
  auto world = std::make_shared<World>(p);
  ObjectPrototype box;
  box.name = "box";
  box.kind = ObjectKind::kPole;
  box.mesh.addBox(Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(0.5f, 2.0f, 1.0f), 0.0f, Material::kMetal, Material::kMetal);
  box.height = 2.0f;
  box.radius = 2.1f;
  world->prototypes().push_back(box);
  ObjectInstance inst;
  inst.prototype = 0;
  inst.position = Eigen::Vector3f(30, 30, 0);
  inst.yaw = yaw;
  world->instances().push_back(inst);
  return world;
}
}  // namespace

// ---- building blocks ----

TEST(SimulationRandom, CounterBasedDrawsRepeatAndAreUniform) {
  Random a(42, 1, 2, 3), b(42, 1, 2, 3), c(42, 1, 2, 4);
  EXPECT_EQ(a.next(), b.next());
  EXPECT_NE(Random(42, 1, 2, 3).next(), c.next());
  Random r(7);
  double sum = 0, sum2 = 0, nsum = 0, nsum2 = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double u = r.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    sum2 += u * u;
    const double z = r.normal();
    nsum += z;
    nsum2 += z * z;
  }
  EXPECT_NEAR(sum / n, 0.5, 0.01);
  EXPECT_NEAR(sum2 / n - 0.25, 1.0 / 12.0, 0.01);
  EXPECT_NEAR(nsum / n, 0.0, 0.02);
  EXPECT_NEAR(nsum2 / n, 1.0, 0.02);
  EXPECT_LE(std::abs(fractalNoise(5, 12.3, 4.5, 4)), 1.0);
}

TEST(SimulationMesh, PrimitivesAreClosedAndWoundOutward) {
  TriangleMesh box;
  box.addBox(Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(1, 2, 3), 0.3f, Material::kWall, Material::kRoof);
  EXPECT_NEAR(box.signedVolume(), 48.0, 1e-3);
  TriangleMesh frustum;
  frustum.addFrustum(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 2, 5), 1.0f, 0.5f, 24, Material::kBark);
  EXPECT_GT(frustum.signedVolume(), 0.0);
  TriangleMesh cone;
  cone.addCone(Eigen::Vector3f(0, 0, 0), 2.0f, 3.0f, 32, Material::kNeedles);
  EXPECT_NEAR(cone.signedVolume(), 3.14159 * 4 * 3 / 3, 0.3);
  TriangleMesh ellipsoid;
  ellipsoid.addEllipsoid(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 2, 3), 16, 32, Material::kLeaves);
  EXPECT_NEAR(ellipsoid.signedVolume(), 4.0 / 3.0 * 3.14159 * 6, 1.0);
  TriangleMesh gable;
  gable.addGable(Eigen::Vector3f(0, 0, 5), Eigen::Vector2f(4, 3), 0.7f, 2.0f, Material::kRoof);
  EXPECT_NEAR(gable.signedVolume(), 0.5 * 6 * 2 * 8, 1e-3);
  EXPECT_THROW(box.addTriangle(0, 1, 99, Material::kWall), InvalidInputError);
}

TEST(SimulationWorld, SameParametersSameWorldAndVolumesWoundOutward) {
  WorldOptions p;
  p.size_x = p.size_y = 150.0;
  p.seed = 3;
  const auto a = generateWorld(p), b = generateWorld(p);
  ASSERT_EQ(a->getInstances().size(), b->getInstances().size());
  ASSERT_GT(a->getInstances().size(), 100u);
  for (std::size_t i = 0; i < a->getInstances().size(); ++i) {
    EXPECT_EQ(a->getInstances()[i].prototype, b->getInstances()[i].prototype);
    EXPECT_EQ(a->getInstances()[i].position, b->getInstances()[i].position);
  }
  p.seed = 4;
  EXPECT_NE(generateWorld(p)->getInstances().size(), a->getInstances().size());
  // Every prototype's foliage is a closed volume wound outward (the lidar tells entering from leaving by it).
  for (const auto& proto : a->getPrototypes()) EXPECT_GE(proto.mesh.signedVolume(isVolume), 0.0) << proto.name;
  EXPECT_FALSE(a->getPaths().empty());
  EXPECT_EQ(a->getTestRegions().size(), 2u);
  // Trails are painted on the terrain and kept free of trunks.
  const Terrain& t = a->getTerrain();
  const Eigen::Vector2d q = a->getPaths().front().pointAt(10.0);
  EXPECT_EQ(t.getSurface(q.x(), q.y()), Material::kTrail);
  for (const auto& inst : a->getInstances())
    if (a->getPrototypes()[inst.prototype].kind == ObjectKind::kTree)
      EXPECT_NE(t.getSurface(inst.position.x(), inst.position.y()), Material::kTrail);
}

TEST(SimulationWorld, ChangesBetweenDays) {
  WorldOptions p;
  p.size_x = p.size_y = 150.0;
  p.fallen_per_day = 0.05;
  p.removed_per_day = 0.05;
  const auto forest = generateWorld(p);
  const WorldState d0 = forest->getState(0), d2 = forest->getState(2);
  EXPECT_TRUE(d0.changes.empty());
  std::size_t fallen = 0, removed = 0;
  for (const auto& c : d2.changes) {
    fallen += c.kind == ChangeKind::kFallen;
    removed += c.kind == ChangeKind::kRemoved;
  }
  EXPECT_GT(fallen, 0u);
  EXPECT_GT(removed, 0u);
  EXPECT_EQ(d2.instances.size(), d0.instances.size());  // replaced by logs and stumps, ids kept
  EXPECT_FLOAT_EQ(d2.foliage_factor, static_cast<float>(p.foliage_by_day[2]));

  p.kind = WorldKind::kUrban;
  p.block_min = 40.0;
  p.block_max = 60.0;
  const auto town = generateWorld(p);
  EXPECT_FALSE(town->getStaticMeshes().empty());
  EXPECT_FALSE(town->getParkingSlots().empty());
  std::size_t moved = 0;
  for (const auto& c : town->getState(1).changes) moved += c.kind != ChangeKind::kFallen && c.kind != ChangeKind::kRemoved;
  EXPECT_GT(moved, 0u);
  EXPECT_THROW(town->getState(-1), InvalidInputError);
}

TEST(SimulationWorld, RejectsUnusableParameters) {
  WorldOptions p;
  p.size_x = 10.0;
  EXPECT_THROW(generateWorld(p), InvalidInputError);
  p = WorldOptions();
  p.terrain_spacing = 0.0;
  EXPECT_THROW(generateWorld(p), InvalidInputError);
  p = WorldOptions();
  p.variants = 0;
  EXPECT_THROW(generateWorld(p), InvalidInputError);
  EXPECT_THROW(parseWorldKind("desert"), InvalidInputError);
  EXPECT_THROW(parsePlatform("bicycle"), InvalidInputError);
  EXPECT_THROW(parseTraversalMode("warp"), InvalidInputError);
}

// ---- ray tracing ----

TEST(SimulationScene, TerrainHeightsMatchTheRayTracedSurface) {
  WorldOptions p;
  p.size_x = p.size_y = 100.0;
  p.tree_density = p.shrub_density = p.log_density = 0.0;
  p.relief = 20.0;
  const auto world = generateWorld(p);
  EmbreeScene scene(world, 1);
  scene.build(world->getState(0), world->getBounds());
  Random rng(9);
  std::vector<Ray> rays(2000);
  for (auto& r : rays) {
    r.origin = Eigen::Vector3f(static_cast<float>(rng.uniform(1, 99)), static_cast<float>(rng.uniform(1, 99)), 200.0f);
    r.direction = Eigen::Vector3f(0, 0, -1);
  }
  for (auto mode : {TraversalMode::kSingle, TraversalMode::kPacket8, TraversalMode::kPacket16, TraversalMode::kStream}) {
    std::vector<RayHit> hits(rays.size());
    scene.intersect(rays.data(), hits.data(), rays.size(), mode);
    for (std::size_t i = 0; i < rays.size(); ++i) {
      ASSERT_TRUE(hits[i].hit) << toString(mode);
      const double z = rays[i].origin.z() - hits[i].t;
      EXPECT_NEAR(z, world->getTerrain().getHeight(rays[i].origin.x(), rays[i].origin.y()), 2e-3) << toString(mode);
      EXPECT_TRUE(isGround(hits[i].material));
      EXPECT_GT(hits[i].normal.z(), 0.0f);  // terrain faces up
    }
  }
}

TEST(SimulationScene, InstanceNormalsAreInTheMapFrame) {
  // A wall 1 m thick along its local y; turned by 90 degrees it faces +-y in the map.
  const auto world = boxWorld(static_cast<float>(90 * kDeg));
  EmbreeScene scene(world, 1);
  scene.build(world->getState(0), world->getBounds());
  Ray r;
  r.origin = Eigen::Vector3f(30, 20, 1);
  r.direction = Eigen::Vector3f(0, 1, 0);
  RayHit h;
  scene.intersect(&r, &h, 1, TraversalMode::kSingle);
  ASSERT_TRUE(h.hit);
  EXPECT_NEAR(h.t, 10.0 - 0.5, 1e-3);
  EXPECT_EQ(h.material, Material::kMetal);
  EXPECT_NEAR(h.normal.y(), -1.0, 1e-4);  // facing the ray
  EXPECT_EQ(scene.getStatistics().instances, 1u);
  EXPECT_THROW(EmbreeScene(nullptr), InvalidInputError);
  EmbreeScene unbuilt(world, 1);
  EXPECT_THROW(unbuilt.intersect(&r, &h, 1), InvalidInputError);
}

// ---- scanner models ----

TEST(SimulationScanners, RingCountsAnglesAndRates) {
  const ScannerModel vlp16 = ScannerModel::preset("vlp16");
  EXPECT_EQ(vlp16.pattern->getChannels(), 16);
  const auto e16 = elevations(*vlp16.pattern);
  ASSERT_EQ(e16.size(), 16u);
  EXPECT_EQ(*e16.begin(), -1500);
  EXPECT_EQ(*e16.rbegin(), 1500);
  for (long e : e16) EXPECT_EQ((e + 1500) % 200, 0) << e;  // every 2 degrees
  std::vector<Firing> f;
  vlp16.pattern->generate(0, f);
  EXPECT_NEAR(vlp16.pattern->getFramePeriod(), 0.1, 1e-12);
  EXPECT_EQ(f.size(), 1808u * 16u);  // 55.296 us firing cycle at 10 Hz
  EXPECT_TRUE(std::is_sorted(f.begin(), f.end(), [](const Firing& a, const Firing& b) { return a.time < b.time; }));
  EXPECT_LT(f.back().time, 0.1);
  // Clockwise from the back: the first firing points to -x, a quarter turn later to +y.
  EXPECT_LT(f.front().direction.x(), -0.9f);
  EXPECT_GT(f[f.size() / 4].direction.y(), 0.9f);

  const ScannerModel vlp32 = ScannerModel::preset("vlp32c");
  const auto e32 = elevations(*vlp32.pattern);
  EXPECT_EQ(e32.size(), 32u);
  EXPECT_EQ(*e32.begin(), -2500);
  EXPECT_EQ(*e32.rbegin(), 1500);

  // The OS1-64: 64 rings evenly spaced over +-16.6 degrees, 1024 columns per turn, a column fired at once.
  const ScannerModel os1 = ScannerModel::preset("os1_64");
  const auto e64 = elevations(*os1.pattern);
  ASSERT_EQ(e64.size(), 64u);
  EXPECT_EQ(*e64.begin(), -1660);
  EXPECT_EQ(*e64.rbegin(), 1660);
  os1.pattern->generate(0, f);
  ASSERT_EQ(f.size(), 1024u * 64u);
  EXPECT_EQ(f[0].time, f[63].time);
  EXPECT_NEAR(f[64].time - f[0].time, 0.1 / 1024, 1e-12);
  EXPECT_DOUBLE_EQ(os1.range_max, 120.0);

  const ScannerModel push = ScannerModel::preset("pushbroom");
  push.pattern->generate(0, f);
  for (const auto& x : f) EXPECT_LE(std::abs(std::atan2(x.direction.y(), x.direction.x())), 40.0 * kDeg + 1e-6);
  // Mounted looking down: the window's centre points at the ground, the spin axis along the flight.
  EXPECT_NEAR((push.mount_rotation * Eigen::Vector3d::UnitX()).z(), -1.0, 1e-12);
  EXPECT_NEAR((push.mount_rotation * Eigen::Vector3d::UnitZ()).x(), 1.0, 1e-12);

  const ScannerModel livox = ScannerModel::preset("livox_avia");
  std::vector<Firing> f0, f1;
  livox.pattern->generate(0, f0);
  livox.pattern->generate(1, f1);
  ASSERT_EQ(f0.size(), 24000u);
  double max_off = 0, differ = 0;
  for (std::size_t i = 0; i < f0.size(); ++i) {
    max_off = std::max(max_off, std::acos(std::min(1.0f, f0[i].direction.x())) / kDeg);
    differ += (f0[i].direction - f1[i].direction).norm() > 1e-3;
  }
  EXPECT_LE(max_off, 35.0 + 4.0);  // half field of view plus the emitter spread
  EXPECT_GT(max_off, 30.0);
  EXPECT_GT(differ / f0.size(), 0.9);  // non-repetitive: the next frame fires elsewhere

  // The Wild-Places payload: tilted 45 degrees, the mount turning about the vertical at 0.5 Hz.
  const ScannerModel spinning = ScannerModel::preset("vlp16_spinning");
  EXPECT_EQ(spinning.pattern->getChannels(), 16);
  EXPECT_DOUBLE_EQ(spinning.mount_spin_hz, 0.5);
  EXPECT_NEAR((spinning.mount_rotation * Eigen::Vector3d::UnitZ()).z(), std::cos(45 * kDeg), 1e-12);

  EXPECT_THROW(ScannerModel::preset("hdl64"), InvalidInputError);
  SpinningPattern::Options bad;
  EXPECT_THROW(SpinningPattern{bad}, InvalidInputError);  // no lasers
  RosettePattern::Options bad_rosette;
  bad_rosette.half_fov_deg = 95.0;
  EXPECT_THROW(RosettePattern{bad_rosette}, InvalidInputError);
}

// ---- the lidar mechanism ----

TEST(SimulationLidar, DeskewedScansLandOnTheGeometryAndRawScansAreDistorted) {
  WorldOptions p;
  p.size_x = p.size_y = 120.0;
  p.tree_density = 60.0;
  const auto world = generateWorld(p);
  EmbreeScene scene(world, 2);
  scene.build(world->getState(0), world->getBounds());
  PlatformMotion fast = PlatformMotion::preset(Platform::kVehicle);
  fast.speed = 10.0;
  const Trajectory traj = followRoute(*world, world->getPaths().front().points, fast, 5);
  for (const char* name : {"vlp16", "vlp16_spinning"}) {
    SCOPED_TRACE(name);
    ScannerModel m = ScannerModel::preset(name);
    m.range_noise = 0.0;
    m.divergence = 0.0;
    m.dropout = 0.0;
    LidarSimulator sim(scene, m, 11);
    sim.setPointFrame(PointFrame::kDeskewed);
    Scan deskewed, raw;
    sim.scan(traj, 3, 1.0, deskewed);
    sim.setPointFrame(PointFrame::kRaw);
    sim.scan(traj, 3, 1.0, raw);
    ASSERT_GT(deskewed.points.size(), 10000u);
    ASSERT_EQ(raw.points.size(), deskewed.points.size());  // same pulses, same returns: only the frame differs
    std::size_t ground = 0;
    double worst = 0.0, max_shift = 0.0;
    for (std::size_t i = 0; i < deskewed.points.size(); ++i) {
      const Eigen::Vector3d w = deskewed.pose * deskewed.points[i].position.cast<double>();
      if (isGround(deskewed.points[i].label)) {
        worst = std::max(worst, std::abs(w.z() - world->getTerrain().getHeight(w.x(), w.y())));
        ++ground;
      }
      max_shift = std::max(max_shift, static_cast<double>((raw.points[i].position - deskewed.points[i].position).norm()));
      ASSERT_EQ(raw.points[i].time, deskewed.points[i].time);
    }
    EXPECT_GT(ground, 1000u);
    EXPECT_LT(worst, 0.01);     // the pose at the reference time plus the firing-time motion is exact
    EXPECT_GT(max_shift, 0.5);  // 10 m/s over up to 0.1 s (and the spinning mount): raw scans are distorted
    EXPECT_LT(raw.points.front().time, 0.1f);  // point times are offsets within the frame
    EXPECT_EQ(raw.pose.matrix(), deskewed.pose.matrix());
    EXPECT_NEAR((deskewed.pose.translation() - sim.sensorPose(traj.poseAt(1.0), 1.0).translation()).norm(), 0.0, 1e-12);
  }
  // The spinning mount has turned a quarter by half a second later.
  LidarSimulator spinning(scene, ScannerModel::preset("vlp16_spinning"), 1);
  const Eigen::Isometry3d level = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d axis0 = spinning.sensorPose(level, 0.0).linear().col(2), axis1 = spinning.sensorPose(level, 0.5).linear().col(2);
  EXPECT_NEAR(axis0.dot(axis1), std::cos(45 * kDeg) * std::cos(45 * kDeg) * 1.0, 1e-9);  // cos^2(45) + sin^2(45) cos(90)
}

TEST(SimulationLidar, SameOutputAtAnyThreadCountAndTraversalMode) {
  WorldOptions p;
  p.size_x = p.size_y = 100.0;
  const auto world = generateWorld(p);
  EmbreeScene scene(world, 2);
  scene.build(world->getState(0), world->getBounds());
  const Trajectory traj =
      followRoute(*world, world->getPaths().front().points, PlatformMotion::preset(Platform::kHandheld), 1);
  LidarSimulator sim(scene, ScannerModel::preset("vlp32c"), 3);
  Scan reference;
  sim.setThreads(1);
  sim.setTraversalMode(TraversalMode::kSingle);
  sim.scan(traj, 0, 0.0, reference);
  ASSERT_GT(reference.points.size(), 1000u);
  for (auto mode : {TraversalMode::kSingle, TraversalMode::kPacket16, TraversalMode::kStream}) {
    Scan s;
    sim.setThreads(2);
    sim.setTraversalMode(mode);
    sim.scan(traj, 0, 0.0, s);
    ASSERT_EQ(s.points.size(), reference.points.size()) << toString(mode);
    std::size_t same = 0;
    for (std::size_t i = 0; i < s.points.size(); ++i) same += s.points[i].position == reference.points[i].position;
    EXPECT_EQ(same, s.points.size()) << toString(mode);
  }
}

TEST(SimulationLidar, FoliageGivesPartialAndMultipleReturns) {
  WorldOptions p;
  p.size_x = p.size_y = 100.0;
  p.tree_density = 400.0;
  const auto world = generateWorld(p);
  EmbreeScene scene(world, 2);
  scene.build(world->getState(0), world->getBounds());
  const Eigen::Vector2d c(50, 50);
  Trajectory hover;
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = Eigen::Vector3d(c.x(), c.y() + k * 0.5, world->getSurfaceTop(c.x(), c.y()) + 40.0);
    hover.addPose(k, pose);
  }
  LidarSimulator sim(scene, ScannerModel::preset("pushbroom"), 2);
  sim.setPointFrame(PointFrame::kMap);
  Scan s;
  std::size_t second = 0, foliage = 0, ground = 0;
  for (std::uint64_t f = 0; f < 20; ++f) {
    sim.scan(hover, f, 0.01 * f, s);
    for (const auto& q : s.points) {
      second += q.return_index > 0;
      foliage += isVolume(q.label);
      ground += isGround(q.label);
    }
  }
  EXPECT_GT(foliage, 0u);
  EXPECT_GT(second, 0u);   // the rest of the beam went on through the crowns
  EXPECT_GT(ground, 0u);   // and some reached the ground
  sim.setFoliageFactor(0.0f);  // leafless: nothing returns from inside crowns
  sim.scan(hover, 0, 0.0, s);
  for (const auto& q : s.points) EXPECT_FALSE(isVolume(q.label));
}

TEST(SimulationPlanner, RunsRevisitTheSamePlaces) {
  WorldOptions p;
  p.size_x = p.size_y = 300.0;
  const auto world = generateWorld(p);
  TraversalOptions o;
  o.runs = 4;
  o.max_route_length = 200.0;
  const auto runs = planRuns(*world, o);
  ASSERT_EQ(runs.size(), 4u);
  std::set<std::string> names;
  for (std::size_t k = 0; k < runs.size(); ++k) {
    EXPECT_EQ(runs[k].day, static_cast<int>(k));
    names.insert(runs[k].name);
  }
  EXPECT_EQ(names.size(), 4u);
  // Run b walks run a's stretch backwards.
  EXPECT_LT((runs[0].route.front() - runs[1].route.back()).norm(), 1e-6);
  EXPECT_LT((runs[0].route.back() - runs[1].route.front()).norm(), 1e-6);
  auto nearest = [](const Eigen::Vector2d& q, const std::vector<Eigen::Vector2d>& line) {
    double d = 1e300;
    for (const auto& x : line) d = std::min(d, (x - q).norm());
    return d;
  };
  std::size_t shared = 0;
  for (const auto& q : runs[3].route) shared += nearest(q, runs[0].route) < 3.0;
  EXPECT_GT(shared, runs[3].route.size() / 4);
  o.max_route_length = 5.0;
  EXPECT_THROW(planRuns(*world, o), InvalidInputError);
}

// ---- writers ----

/** Field \p name of point \p i of a PCL blob, as T. */
template <typename T>
T blobValue(const pcl::PCLPointCloud2& blob, std::size_t i, const std::string& name) {
  for (const auto& f : blob.fields)
    if (f.name == name) {
      T v;
      std::memcpy(&v, &blob.data[i * blob.point_step + f.offset], sizeof v);
      return v;
    }
  ADD_FAILURE() << "no field " << name;
  return T();
}

TEST(SimulationOutput, PcdFieldsOfTheLibrarysWriterReadByPclAndByTheLibrarysReader) {
  TempDir tmp;
  Random rng(2);
  const std::size_t n = 6;
  PointMatrix xyz(static_cast<Eigen::Index>(n), 3);
  std::vector<float> intensity(n), time(n);
  std::vector<std::uint8_t> label(n);
  for (std::size_t i = 0; i < n; ++i) {
    xyz.row(static_cast<Eigen::Index>(i)) << float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)), float(rng.uniform(0, 9));
    intensity[i] = float(rng.uniform(0, 255));
    time[i] = float(rng.uniform(0, 0.1));
    label[i] = static_cast<std::uint8_t>(rng.below(15));
  }
  io::PcdPointFields all;
  all.intensity = &intensity;
  all.time = &time;
  all.label = &label;
  io::writePointsPCD(tmp / "all.pcd", xyz, all);
  EXPECT_EQ(io::loadPointsPCD(tmp / "all.pcd").points, xyz);
  pcl::PCLPointCloud2 blob;
  ASSERT_EQ(pcl::io::loadPCDFile(tmp / "all.pcd", blob), 0);
  ASSERT_EQ(blob.fields.size(), 6u);
  const char* names[] = {"x", "y", "z", "intensity", "t", "label"};
  for (std::size_t f = 0; f < 6; ++f) {
    EXPECT_EQ(blob.fields[f].name, names[f]);
    EXPECT_EQ(blob.fields[f].datatype, f < 5 ? pcl::PCLPointField::FLOAT32 : pcl::PCLPointField::UINT8);
  }
  ASSERT_EQ(blob.width * blob.height, n);
  EXPECT_EQ(blob.height, 1u);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(blobValue<float>(blob, i, "x"), xyz(static_cast<Eigen::Index>(i), 0));
    EXPECT_EQ(blobValue<float>(blob, i, "intensity"), intensity[i]);
    EXPECT_EQ(blobValue<float>(blob, i, "t"), time[i]);
    EXPECT_EQ(blobValue<std::uint8_t>(blob, i, "label"), label[i]);
  }
  pcl::PointCloud<pcl::PointXYZI> cloud;  // PCL's point types bind the fields by name
  ASSERT_EQ(pcl::io::loadPCDFile(tmp / "all.pcd", cloud), 0);
  EXPECT_EQ(cloud[4].intensity, intensity[4]);
  EXPECT_EQ(cloud[4].y, xyz(4, 1));

  // Organised (the terrain's layout): width x height, labels only.
  io::PcdPointFields grid;
  grid.label = &label;
  grid.width = 3;
  grid.height = 2;
  io::writePointsPCD(tmp / "grid.pcd", xyz, grid);
  ASSERT_EQ(pcl::io::loadPCDFile(tmp / "grid.pcd", blob), 0);
  EXPECT_EQ(blob.width, 3u);
  EXPECT_EQ(blob.height, 2u);
  ASSERT_EQ(blob.fields.size(), 4u);
  EXPECT_EQ(blobValue<std::uint8_t>(blob, 5, "label"), label[5]);
  EXPECT_EQ(io::loadPointsPCD(tmp / "grid.pcd").points, xyz);

  // No point: PCL reads the header (as a PCLPointCloud2: PCL 1.13's fromPCLPointCloud2<PointT> binds a reference
  // to data[0] of an empty vector, undefined behaviour that UBSan reports in the sanitizer build).
  const std::vector<float> none;
  io::PcdPointFields empty;
  empty.intensity = &none;
  io::writePointsPCD(tmp / "none.pcd", PointMatrix(0, 3), empty);
  ASSERT_EQ(pcl::io::loadPCDFile(tmp / "none.pcd", blob), 0);
  EXPECT_EQ(blob.width * blob.height, 0u);
  EXPECT_EQ(blob.fields.size(), 4u);
  EXPECT_THROW(io::writePointsPCD(tmp / "no/such/dir.pcd", xyz, all), IOError);
  EXPECT_THROW(io::writePointsPCD(tmp / "bad.pcd", xyz.topRows(2), all), InvalidInputError);  // 6 values, 2 points
  grid.width = 4;
  EXPECT_THROW(io::writePointsPCD(tmp / "bad.pcd", xyz, grid), InvalidInputError);
}

TEST(SimulationOutput, RunsReadBackThroughTheDatasetsReader) {
  TempDir tmp;
  Random rng(11);
  const double origin = 1.7e9 + 36000.0;
  SequenceWriter writer(tmp / "run", tmp / "labels", true, origin);
  std::vector<Scan> scans(5);
  for (std::size_t k = 0; k < scans.size(); ++k) {
    Scan& s = scans[k];
    s.time = 0.1 * static_cast<double>(k) + 1.0 / 3.0;
    const Eigen::Vector3d axis(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.2, 1));
    s.pose = Eigen::Translation3d(rng.uniform(0, 800), rng.uniform(0, 800), rng.uniform(0, 90)) *
             Eigen::AngleAxisd(rng.uniform(-3, 3), axis.normalized());
    for (std::size_t i = 0; i < 20 + k; ++i) {
      ScanPoint p;
      p.position = Eigen::Vector3f(float(rng.uniform(-60, 60)), float(rng.uniform(-60, 60)), float(rng.uniform(-3, 20)));
      p.intensity = float(rng.uniform(0, 255));
      p.time = float(rng.uniform(0, 0.1));
      p.label = static_cast<Material>(rng.below(15));
      s.points.push_back(p);
    }
    writer.write(s);
  }
  writer.finish("{}\n");
  EXPECT_EQ(writer.getScans(), scans.size());
  EXPECT_TRUE(fs::exists(tmp / "run/run.json"));

  const datasets::Sequence seq = datasets::readSequence(tmp / "run", datasets::SequenceLayout::kSequence);
  ASSERT_EQ(seq.size(), scans.size());
  for (std::size_t k = 0; k < scans.size(); ++k) {
    SCOPED_TRACE(k);
    const datasets::SequenceFrame& f = seq.frames[k];
    const Eigen::Isometry3d& truth = scans[k].pose;
    // 17 significant digits: times and translations read back as the same doubles, rotations within the
    // reader's nearest-rotation step.
    EXPECT_EQ(f.time, origin + scans[k].time);
    EXPECT_EQ(f.pose.translation(), truth.translation());
    EXPECT_LE((f.pose.linear() - truth.linear()).norm(), 1e-12 * truth.linear().norm());
    EXPECT_LE((f.pose.matrix() - truth.matrix()).norm(), 1e-12 * truth.matrix().norm());
    const io::LoadedCloud cloud = seq.loadFrame(k);
    ASSERT_EQ(cloud.points.rows(), static_cast<Eigen::Index>(scans[k].points.size()));
    pcl::PCLPointCloud2 blob;
    ASSERT_EQ(pcl::io::loadPCDFile(f.file, blob), 0);
    ASSERT_EQ(blob.fields.size(), 5u);
    const std::string labels = io::readFile(tmp / ("labels/" + fs::path(f.file).stem().string() + ".labels"));
    ASSERT_EQ(labels.size(), scans[k].points.size());
    for (std::size_t i = 0; i < scans[k].points.size(); ++i) {
      const ScanPoint& p = scans[k].points[i];
      EXPECT_EQ(cloud.points.row(static_cast<Eigen::Index>(i)), p.position.transpose());
      EXPECT_EQ(blobValue<float>(blob, i, "intensity"), p.intensity);
      EXPECT_EQ(blobValue<float>(blob, i, "t"), p.time);
      EXPECT_EQ(static_cast<std::uint8_t>(labels[i]), static_cast<std::uint8_t>(p.label));
    }
  }
}

TEST(SimulationOutput, TilesListedInTheDatasetsLayoutAndIndependentOfBuffering) {
  TempDir tmp;
  std::vector<ScanPoint> points;
  Random rng(4);
  for (int i = 0; i < 5000; ++i) {
    ScanPoint q;
    q.position = Eigen::Vector3f(static_cast<float>(rng.uniform(-2, 102)), static_cast<float>(rng.uniform(0, 100)), 1);
    q.intensity = static_cast<float>(rng.uniform(0, 255));
    q.label = static_cast<Material>(rng.below(15));
    points.push_back(q);
  }
  for (std::size_t buffer : {std::size_t(1) << 20, std::size_t(100)}) {
    const std::string dir = tmp / ("tiles" + std::to_string(buffer));
    TiledMapWriter w(dir, dir + "/labels", Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(100, 100)), 40.0,
                     buffer);
    for (std::size_t k = 0; k < points.size(); k += 700)
      w.add(std::vector<ScanPoint>(points.begin() + k, points.begin() + std::min(points.size(), k + 700)));
    w.finish();
    EXPECT_EQ(w.getTiles(), 9u);
    EXPECT_EQ(w.getPoints(), points.size());
  }
  expectSameTree(tmp / "tiles1048576", tmp / "tiles100");
  for (const auto& e : fs::directory_iterator(tmp / "tiles100"))
    EXPECT_NE(e.path().filename().string().rfind(".spill", 0), 0u) << "spill files must be removed";

  // tiles.csv: the 8 columns of the datasets layout, read back by its reader.
  std::ifstream csv(tmp / "tiles100/tiles.csv");
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  EXPECT_EQ(line, "file,xmin,ymin,xmax,ymax,ox,oy,oz");
  while (std::getline(csv, line)) EXPECT_EQ(std::count(line.begin(), line.end(), ','), 7) << line;
  const datasets::TiledMap map = datasets::TiledMap::readTilesCsv(tmp / "tiles100/tiles.csv");
  ASSERT_EQ(map.tiles.size(), 9u);
  std::size_t total = 0;
  for (const auto& t : map.tiles) {
    SCOPED_TRACE(t.file);
    EXPECT_EQ(t.origin, Eigen::Vector3d::Zero());
    EXPECT_GE(t.xmin, 0.0);
    EXPECT_LE(t.xmax, 100.0);  // the last column of tiles is clipped to the map: [80, 100]
    EXPECT_DOUBLE_EQ(t.xmax - t.xmin, t.xmin == 80.0 ? 20.0 : 40.0);
    const io::LoadedCloud c = io::loadPointsPCD(t.file);
    total += static_cast<std::size_t>(c.points.rows());
    const std::string stem = fs::path(t.file).stem().string();
    EXPECT_EQ(io::readFile(tmp / ("tiles100/labels/" + stem + ".labels")).size(), static_cast<std::size_t>(c.points.rows()));
    for (Eigen::Index i = 0; i < c.points.rows(); ++i) {
      const Eigen::Vector3d p = c.points.row(i).transpose().cast<double>() + t.origin;
      // Points just outside the map go to the edge tiles.
      EXPECT_TRUE((p.x() >= t.xmin || t.xmin == 0.0) && (p.x() < t.xmax || t.xmax == 100.0) && p.y() >= t.ymin &&
                  (p.y() < t.ymax || t.ymax == 100.0));
    }
  }
  EXPECT_EQ(total, points.size());
  pcl::PointCloud<pcl::PointXYZI> tile;
  ASSERT_EQ(pcl::io::loadPCDFile(map.tiles.front().file, tile), 0);
  bool found = false;
  for (const auto& p : points)
    found |= p.position.x() == tile[0].x && p.position.y() == tile[0].y && p.intensity == tile[0].intensity;
  EXPECT_TRUE(found) << "the first point of a tile carries its intensity";
}

// ---- whole worlds ----

class SimulatedWorld : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new TempDir();
    SimulationOptions c = smallConfig(WorldKind::kForest, 5);
    c.realism = true;
    c.pictures = true;
    summary_ = new SimulationSummary(WorldSimulation(c).run(tmp_->file("forest")));
  }
  static void TearDownTestSuite() {
    delete summary_;
    delete tmp_;
  }
  static std::string dir() { return tmp_->file("forest"); }
  static TempDir* tmp_;
  static SimulationSummary* summary_;
};
TempDir* SimulatedWorld::tmp_ = nullptr;
SimulationSummary* SimulatedWorld::summary_ = nullptr;

TEST_F(SimulatedWorld, WritesTheDocumentedLayout) {
  for (const char* f : {"world.json", "world.png", "realism.json", "aerial/tiles.csv", "truth/terrain.pcd",
                        "truth/objects.csv", "truth/changes.csv", "truth/paths.csv", "truth/test_regions.csv",
                        "pictures/submaps_side.png"})
    EXPECT_TRUE(fs::exists(dir() + "/" + f)) << f;
  const auto world = nlohmann::json::parse(io::readFile(dir() + "/world.json"));
  EXPECT_EQ(world["format_version"], 1);
  EXPECT_EQ(world["kind"], "forest");
  EXPECT_EQ(world["seed"], 5);
  ASSERT_EQ(world["runs"].size(), 2u);
  for (const auto& run : world["runs"]) {
    const std::string rd = dir() + "/" + run["directory"].get<std::string>();
    std::ifstream poses(rd + "/poses.txt"), times(rd + "/times.txt");
    std::size_t n = 0;
    double last = -1;
    for (std::string pl, tl; std::getline(poses, pl) && std::getline(times, tl); ++n) {
      std::istringstream is(pl);
      double v;
      int count = 0;
      while (is >> v) ++count;
      EXPECT_EQ(count, 12);
      EXPECT_GT(std::stod(tl), last);  // increasing
      last = std::stod(tl);
      char name[32];
      std::snprintf(name, sizeof(name), "/scans/%06zu.pcd", n);
      ASSERT_TRUE(fs::exists(rd + name)) << name;
    }
    EXPECT_EQ(n, run["scans"].get<std::size_t>());
    EXPECT_GT(n, 3u);
    EXPECT_EQ(datasets::readSequence(rd, datasets::SequenceLayout::kSequence).size(), n);
    const auto run_json = nlohmann::json::parse(io::readFile(rd + "/run.json"));
    EXPECT_EQ(run_json["fields"], nlohmann::json::array({"x", "y", "z", "intensity"}));
    pcl::PCLPointCloud2 blob;
    ASSERT_EQ(pcl::io::loadPCDFile(rd + "/scans/000000.pcd", blob), 0);
    ASSERT_EQ(blob.fields.size(), 4u);
    EXPECT_EQ(blob.fields[3].name, "intensity");
  }
  // Tiles: one line per file, labels beside them in truth/, one byte per point.
  WorldReader reader(dir());
  ASSERT_FALSE(reader.getTiles().empty());
  std::size_t points = 0;
  for (const auto& t : reader.getTiles()) {
    const auto pts = WorldReader::loadPoints(dir() + "/aerial/" + t.file);
    points += pts.size();
    const std::string stem = t.file.substr(0, t.file.size() - 4);
    EXPECT_EQ(readLabels(dir() + "/truth/aerial_labels/" + stem + ".labels").size(), pts.size());
  }
  EXPECT_EQ(points, reader.aerialPoints());
  EXPECT_EQ(points, world["aerial"]["points"].get<std::size_t>());
  EXPECT_EQ(datasets::TiledMap::readTilesCsv(dir() + "/aerial/tiles.csv").tiles.size(),
            world["aerial"]["tiles"].get<std::size_t>());
  // No staging directories left beside the output.
  for (const auto& e : fs::directory_iterator(tmp_->path()))
    EXPECT_EQ(e.path().filename().string().find(".partial."), std::string::npos);
  const auto realism = nlohmann::json::parse(io::readFile(dir() + "/realism.json"));
  EXPECT_EQ(realism["runs"].size(), 2u);
  EXPECT_GT(summary_->raysPerSecond(), 0.0);
}

TEST_F(SimulatedWorld, ScansMovedByTheirPosesLieOnTheTerrain) {
  const WorldReader reader(dir());
  ASSERT_FALSE(reader.getRuns().empty());
  for (std::size_t r = 0; r < reader.getRuns().size(); ++r) {
    const auto& run = reader.getRuns()[r];
    std::vector<double> errors;
    for (std::size_t i = 0; i < run.poses.size(); ++i) {
      const auto labels = readLabels(scanLabels(dir(), run.name, i));
      const auto points = reader.loadScan(r, i);
      ASSERT_EQ(labels.size(), points.size());
      for (std::size_t k = 0; k < points.size(); k += 7)
        if (isGround(static_cast<Material>(labels[k]))) {
          const Eigen::Vector3d w = run.poses[i] * points[k].cast<double>();
          errors.push_back(std::abs(w.z() - reader.getTerrain().getHeight(w.x(), w.y())));
        }
    }
    ASSERT_GT(errors.size(), 100u);
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    // Raw scans: range noise, divergence and the sway during a sweep (not deskewed) - centimetres, not metres.
    EXPECT_LT(errors[errors.size() / 2], 0.08) << run.name;
  }
}

TEST_F(SimulatedWorld, AerialSeesCrownsAndGroundSeesTrunks) {
  const WorldReader reader(dir());
  std::map<Material, double> aerial, ground;
  double aerial_n = 0, ground_n = 0;
  for (const auto& t : reader.getTiles()) {
    const std::string stem = t.file.substr(0, t.file.size() - 4);
    for (auto l : readLabels(dir() + "/truth/aerial_labels/" + stem + ".labels"))
      if (!isGround(static_cast<Material>(l))) aerial[static_cast<Material>(l)] += 1, aerial_n += 1;
  }
  for (const auto& run : reader.getRuns())
    for (std::size_t i = 0; i < run.poses.size(); ++i) {
      for (auto l : readLabels(scanLabels(dir(), run.name, i)))
        if (!isGround(static_cast<Material>(l))) ground[static_cast<Material>(l)] += 1, ground_n += 1;
    }
  ASSERT_GT(aerial_n, 1000);
  ASSERT_GT(ground_n, 1000);
  const double aerial_crown = (aerial[Material::kLeaves] + aerial[Material::kNeedles]) / aerial_n;
  const double ground_crown = (ground[Material::kLeaves] + ground[Material::kNeedles]) / ground_n;
  const double aerial_stems = (aerial[Material::kBark] + aerial[Material::kShrub] + aerial[Material::kDeadWood]) / aerial_n;
  const double ground_stems = (ground[Material::kBark] + ground[Material::kShrub] + ground[Material::kDeadWood]) / ground_n;
  // The spinning handheld sweeps the canopy too, but from below: more trunks and undergrowth, fewer crown points.
  EXPECT_GT(aerial_crown, 0.7);
  EXPECT_GT(aerial_crown, ground_crown + 0.1);
  EXPECT_GT(ground_stems, 2.0 * aerial_stems);
}

// ---- determinism and failures ----

TEST(SimulationDeterminism, SameSeedSameBytesAtAnyThreadCount) {
  TempDir tmp;
  SimulationOptions c = smallConfig(WorldKind::kUrban, 9);
  c.aerial.scanner = "pushbroom";
  c.aerial.frame_stride = 8;
  c.point_times = true;
  WorldSimulation(c).run(tmp / "a");
  WorldSimulation(c).run(tmp / "b");
  expectSameTree(tmp / "a", tmp / "b");
  c.threads = 1;
  c.traversal_mode = TraversalMode::kSingle;
  WorldSimulation(c).run(tmp / "c");
  expectSameTree(tmp / "a", tmp / "c");
  c.world.seed = 10;
  WorldSimulation(c).run(tmp / "d");
  EXPECT_NE(io::readFile(tmp / "a/truth/objects.csv"), io::readFile(tmp / "d/truth/objects.csv"));
  const auto run = nlohmann::json::parse(io::readFile(tmp / "a/world.json"))["runs"][0];
  const auto run_json = nlohmann::json::parse(io::readFile(tmp / ("a/" + run["directory"].get<std::string>() + "/run.json")));
  EXPECT_EQ(run_json["fields"].size(), 5u);  // with the per-point time
}

TEST(SimulationFailures, NothingHalfWrittenAndExistingOutputKept) {
  TempDir tmp;
  SimulationOptions c = smallConfig(WorldKind::kForest, 2);
  c.traversal.runs = 1;
  c.aerial.enabled = false;
  fs::create_directories(tmp / "exists");
  io::writeFileAtomically(tmp / "exists/keep.txt", "mine");
  EXPECT_THROW(WorldSimulation(c).run(tmp / "exists"), InvalidInputError);
  EXPECT_EQ(io::readFile(tmp / "exists/keep.txt"), "mine");
  // A read-only parent: the staging directory cannot be made; nothing appears.
  fs::create_directories(tmp / "ro");
  fs::permissions(tmp / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() != 0) EXPECT_THROW(WorldSimulation(c).run(tmp / "ro/world"), IOError);
  fs::permissions(tmp / "ro", fs::perms::owner_all);
  // A failure half-way (the planned scanner does not exist) leaves no trace.
  c.traversal.sensors = {{"vlp16", Platform::kHandheld}};
  WorldSimulation sim(c);
  SimulationOptions bad = c;
  bad.traversal.sensors = {{"nonesuch", Platform::kHandheld}};
  EXPECT_THROW(WorldSimulation{bad}, InvalidInputError);
  EXPECT_THROW(SimulationOptions::preset("huge", WorldKind::kForest, 1), InvalidInputError);
  // Overwrite replaces atomically.
  sim.run(tmp / "exists", true);
  EXPECT_FALSE(fs::exists(tmp / "exists/keep.txt"));
  EXPECT_TRUE(fs::exists(tmp / "exists/world.json"));
  for (const auto& e : fs::directory_iterator(tmp.path())) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".partial."), std::string::npos) << name;
    EXPECT_EQ(name.find(".old."), std::string::npos) << name;
  }
}

TEST(SimulationTool, ExitCodes) {
  const std::string tool = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_simulate";
  if (!pcl_hfl_test::pathExists(tool)) GTEST_SKIP() << tool << " is not built";
  TempDir tmp;
  int rc = -1;
  const std::string help = pcl_hfl_test::runCommand(tool + " -h 2>&1", &rc);
  EXPECT_EQ(rc, 0);
  EXPECT_NE(help.find("Example"), std::string::npos);
  pcl_hfl_test::runCommand(tool + " 2>/dev/null", &rc);
  EXPECT_EQ(rc, 2);  // no output
  pcl_hfl_test::runCommand(tool + " -o " + tmp.file("w") + " --kind desert 2>/dev/null", &rc);
  EXPECT_EQ(rc, 2);
  pcl_hfl_test::runCommand(tool + " -o " + tmp.file("w") + " --scanners vlp16:unicycle 2>/dev/null", &rc);
  EXPECT_EQ(rc, 2);
  fs::create_directories(tmp / "taken");
  const std::string err = pcl_hfl_test::runCommand(tool + " -o " + tmp.file("taken") + " -q 2>&1", &rc);
  EXPECT_EQ(rc, 1);
  EXPECT_NE(err.find("exists"), std::string::npos) << err;
  pcl_hfl_test::runCommand(tool + " -o " + tmp.file("small") +
                               " -q --size 60 --runs 1 --route-length 20 --frame-stride 20 --no-aerial --no-realism"
                               " --threads 2 2>/dev/null",
                           &rc);
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(fs::exists(tmp / "small/world.json"));
}
