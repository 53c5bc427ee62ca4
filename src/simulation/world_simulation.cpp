// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/world_simulation.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/simulation/random.h>
#include <pcl_hfl/simulation/realism_check.h>
#include <pcl_hfl/simulation/sequence_writer.h>
#include <pcl_hfl/simulation/tiled_map_writer.h>
#include <pcl_hfl/simulation/truth_writer.h>
#include <pcl_hfl/simulation/world_generator.h>
#include <pcl_hfl/simulation/world_picture.h>
#include <pcl_hfl/simulation/world_reader.h>

namespace pcl_hfl {
namespace simulation {

namespace {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;
constexpr int kFormatVersion = 1;
constexpr double kEpoch = 1.7e9;  // a UNIX-like clock: day d of the world starts at kEpoch + d days
enum : std::uint64_t { kKeyRunMotion = 3001, kKeyRunRays, kKeyAerialMotion, kKeyAerialRays };

/** A float setting as JSON shows it: 0.85, not 0.8500000238418579. */
double decimal(float v) { return std::round(static_cast<double>(v) * 1e6) / 1e6; }

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

const char* describe(PointFrame f) {
  switch (f) {
    case PointFrame::kRaw: return "sensor frame at each point's firing time (not deskewed)";
    case PointFrame::kDeskewed: return "sensor frame at the scan's reference time (deskewed)";
    case PointFrame::kMap: return "map frame";
  }
  return "?";
}

json scannerJson(const ScannerModel& m) {
  return {{"name", m.name},
          {"pattern", m.pattern->getName()},
          {"channels", m.pattern->getChannels()},
          {"frame_period_s", m.pattern->getFramePeriod()},
          {"range_min_m", m.range_min},
          {"range_max_m", m.range_max},
          {"range_noise_m", m.range_noise},
          {"dropout", m.dropout},
          {"divergence_rad", m.divergence},
          {"max_returns", m.max_returns}};
}

/** The trajectory time at which \p length metres have been travelled after \p t0 (or the end). */
double chunkEnd(const Trajectory& traj, double t0, double length) {
  const auto& times = traj.getTimes();
  const auto& pos = traj.getPositions();
  auto i = static_cast<std::size_t>(std::lower_bound(times.begin(), times.end(), t0) - times.begin());
  double travelled = 0.0;
  for (; i + 1 < times.size() && travelled < length; ++i) travelled += (pos[i + 1] - pos[i]).head<2>().norm();
  return i < times.size() ? times[i] : traj.getEndTime();
}

/** Scans the frames of a trajectory, rebuilding the scene region whenever the next frame would leave it. */
class FrameLoop {
 public:
  FrameLoop(EmbreeScene& scene, const WorldState& state, const LidarSimulator& sim, double chunk, SimulationSummary& s)
      : scene_(scene), state_(state), sim_(sim), chunk_(chunk), summary_(s) {}

  template <typename Sink>
  void run(const Trajectory& platform, int stride, RunSummary& run, const WorldSimulation::ProgressCallback& progress,
           const std::string& stage, Sink&& sink) {
    const double period = sim_.getModel().pattern->getFramePeriod();
    const auto frames = static_cast<std::uint64_t>(std::floor((platform.getEndTime() - platform.getStartTime()) / period));
    const std::uint64_t total = (frames + stride - 1) / stride;
    Eigen::AlignedBox2d core;  // sensor positions the current region serves
    Scan scan;
    for (std::uint64_t f = 0, done = 0; f < frames; f += static_cast<std::uint64_t>(stride), ++done) {
      const double t0 = platform.getStartTime() + f * period;
      const Eigen::AlignedBox2d need = platform.bounds(t0, t0 + period);
      if (core.isEmpty() || !core.contains(need)) {
        core = platform.bounds(t0, chunkEnd(platform, t0, chunk_));
        core.extend(need);
        const double reach = sim_.reach() + 1.0;
        scene_.build(state_, Eigen::AlignedBox2d(Eigen::Vector2d(core.min().array() - reach),
                                                 Eigen::Vector2d(core.max().array() + reach)));
        ++summary_.scene_builds;
        summary_.scene_build_seconds += scene_.getStatistics().build_seconds;
        summary_.unique_triangles_max = std::max(summary_.unique_triangles_max, scene_.getStatistics().unique_triangles);
        summary_.instanced_triangles_max =
            std::max(summary_.instanced_triangles_max, scene_.getStatistics().instanced_triangles);
      }
      const auto c0 = std::chrono::steady_clock::now();
      sim_.scan(platform, f, t0, scan);
      run.ray_seconds += secondsSince(c0);
      run.pulses += scan.pulses;
      run.rays += scan.rays;
      run.points += scan.points.size();
      ++run.scans;
      sink(scan);
      if (progress) progress(stage, done + 1, total);
    }
  }

 private:
  EmbreeScene& scene_;
  const WorldState& state_;
  const LidarSimulator& sim_;
  double chunk_;
  SimulationSummary& summary_;
};

/** Sample pictures in <dir>/pictures/: the middle scan of the first run from above, the ground and aerial submaps
 *  at that place from above and as a 10 m side slab, and the aerial tile holding it. */
void writePictures(const std::string& dir) {
  const WorldReader reader(dir);
  fs::create_directories(dir + "/pictures");
  if (reader.getRuns().empty() || reader.getRuns().front().times.empty()) return;
  const auto& run = reader.getRuns().front();
  const std::size_t mid = run.times.size() / 2;
  PointLayer scan{"scan " + std::to_string(mid), reader.loadScan(0, mid)};
  io::writeFileAtomically(dir + "/pictures/scan_top.png",
                          renderPointsPng({scan}, PictureView::kTop, 900, 900, run.name + " scan from above"));
  Eigen::Vector2d centre;
  PointLayer ground{"ground submap", reader.aggregate(0, run.times[mid], 2.0, 30.0, &centre), false, 230, 90, 20};
  PointLayer air{"aerial", reader.aerialDisc(centre, 30.0), false, 30, 110, 230};
  io::writeFileAtomically(dir + "/pictures/submaps_top.png",
                          renderPointsPng({air, ground}, PictureView::kTop, 900, 900, "30 m submaps: ground and aerial"));
  auto slab = [&](const PointLayer& l) {
    PointLayer out = l;
    out.points.clear();
    for (const auto& p : l.points)
      if (std::abs(p.y() - centre.y()) < 5.0) out.points.push_back(p);
    return out;
  };
  io::writeFileAtomically(dir + "/pictures/submaps_side.png",
                          renderPointsPng({slab(air), slab(ground)}, PictureView::kSide, 1200, 600,
                                          "side view of a 10 m slab: ground and aerial"));
  for (const auto& t : reader.getTiles())
    if (t.bounds.contains(centre)) {
      PointLayer tile{t.file, WorldReader::loadPoints(dir + "/aerial/" + t.file)};
      io::writeFileAtomically(dir + "/pictures/aerial_tile_top.png",
                              renderPointsPng({tile}, PictureView::kTop, 900, 900, "aerial " + t.file));
    }
}

/** Removes a staging directory unless committed. */
class Staging {
 public:
  explicit Staging(std::string path) : path_(std::move(path)) {}
  ~Staging() {
    if (!committed_) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  void commit() { committed_ = true; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  bool committed_ = false;
};
}  // namespace

SimulationOptions SimulationOptions::preset(const std::string& scale, WorldKind kind, std::uint64_t seed) {
  SimulationOptions c;
  c.scale = scale;
  c.world.kind = kind;
  c.world.seed = seed;
  const bool forest = kind == WorldKind::kForest;
  if (scale == "tiny") {
    c.world.size_x = c.world.size_y = 250.0;
    c.world.variants = 4;
    c.traversal.runs = 2;
    c.traversal.max_route_length = forest ? 60.0 : 150.0;
    c.traversal.frame_stride = forest ? 10 : 5;
    c.aerial.frame_stride = 16;
    c.aerial.speed = 10.0;
    c.aerial.tile_size = 125.0;
  } else if (scale == "standard") {
    c.world.size_x = c.world.size_y = 800.0;
    c.world.variants = 6;
    c.traversal.runs = 3;
    c.traversal.max_route_length = forest ? 700.0 : 1500.0;
    c.traversal.frame_stride = forest ? 10 : 5;
    c.aerial.frame_stride = 8;
    c.aerial.speed = 10.0;
    c.aerial.tile_size = 200.0;
  } else {
    throw InvalidInputError("unknown scale '" + scale + "' (tiny | standard)");
  }
  return c;
}

double SimulationSummary::raysPerSecond() const {
  double rays = static_cast<double>(aerial.rays), seconds = aerial.ray_seconds;
  for (const auto& r : runs) rays += static_cast<double>(r.rays), seconds += r.ray_seconds;
  return seconds > 0 ? rays / seconds : 0.0;
}

WorldSimulation::WorldSimulation(const SimulationOptions& config) : config_(config) {
  if (!(config_.chunk_length >= 10.0)) throw InvalidInputError("chunk length must be at least 10 m");
  if (config_.aerial.enabled) {
    ScannerModel::preset(config_.aerial.scanner);  // validates the name
    if (!(config_.aerial.altitude >= 10.0) || !(config_.aerial.line_spacing >= 5.0) || !(config_.aerial.speed > 0) ||
        config_.aerial.frame_stride < 1 || !(config_.aerial.tile_size >= 10.0) || config_.aerial.day < 0 ||
        config_.aerial.margin < 0)
      throw InvalidInputError("aerial survey: altitude >= 10 m, spacing >= 5 m, tile >= 10 m, positive speed and stride");
  }
  for (const auto& s : config_.traversal.sensors) ScannerModel::preset(s.first);
}

void WorldSimulation::log(const std::string& line) const {
  if (log_) log_(line);
}

SimulationSummary WorldSimulation::run(const std::string& out_dir, bool overwrite) {
  const auto t_start = std::chrono::steady_clock::now();
  if (out_dir.empty()) throw InvalidInputError("no output directory");
  const fs::path target = fs::path(out_dir).lexically_normal();
  if (fs::exists(target) && !overwrite)
    throw InvalidInputError("'" + target.string() + "' exists (choose another directory, or overwrite)");
  Staging staging(target.string() + ".partial." + std::to_string(::getpid()));
  std::error_code ec;
  fs::remove_all(staging.path(), ec);
  fs::create_directories(staging.path(), ec);
  if (ec) throw IOError("cannot create '" + staging.path() + "': " + ec.message());
  const std::string dir = staging.path();
  SimulationSummary summary;

  // World and its ground truth.
  auto t0 = std::chrono::steady_clock::now();
  const World::ConstPtr world = generateWorld(config_.world);
  summary.world_seconds = secondsSince(t0);
  summary.prototypes = world->getPrototypes().size();
  const auto runs = planRuns(*world, config_.traversal);
  std::vector<int> days;
  for (const auto& r : runs) days.push_back(r.day);
  if (config_.aerial.enabled) days.push_back(config_.aerial.day);
  writeWorldTruth(*world, days, dir + "/truth");
  summary.instances = world->getState(0).instances.size();
  log("world: " + toString(config_.world.kind) + " " + std::to_string(static_cast<int>(world->getTerrain().getSizeX())) +
      " x " + std::to_string(static_cast<int>(world->getTerrain().getSizeY())) + " m, " +
      std::to_string(summary.instances) + " objects from " + std::to_string(summary.prototypes) + " prototypes");

  t0 = std::chrono::steady_clock::now();
  EmbreeScene scene(world, config_.threads);
  summary.prototype_bvh_seconds = secondsSince(t0);
  MapOverlay overlay;
  json runs_json = json::array();

  for (std::size_t k = 0; k < runs.size(); ++k) {
    const RunSpec& spec = runs[k];
    const auto r0 = std::chrono::steady_clock::now();
    const WorldState state = world->getState(spec.day);
    const ScannerModel model = ScannerModel::preset(spec.scanner);
    const PlatformMotion motion = PlatformMotion::preset(spec.platform);
    const Trajectory traj = followRoute(*world, spec.route, motion, hashKeys(config_.world.seed, kKeyRunMotion, k));
    LidarSimulator sim(scene, model, hashKeys(config_.world.seed, kKeyRunRays, k));
    sim.setFoliageFactor(state.foliage_factor);
    sim.setPointFrame(config_.scan_frame);
    sim.setTraversalMode(config_.traversal_mode);
    sim.setThreads(config_.threads);
    const double time_origin = kEpoch + 86400.0 * spec.day + 36000.0;
    SequenceWriter writer(dir + "/runs/" + spec.name,
                          config_.scan_labels ? dir + "/truth/scan_labels/" + spec.name : std::string(),
                          config_.point_times, time_origin);
    RunSummary rs;
    rs.name = spec.name;
    rs.length = traj.length();
    FrameLoop loop(scene, state, sim, config_.chunk_length, summary);
    loop.run(traj, spec.frame_stride, rs, progress_, spec.name, [&](const Scan& scan) { writer.write(scan); });
    const double period = model.pattern->getFramePeriod();
    json rj = {{"name", spec.name},
               {"format_version", kFormatVersion},
               {"scanner", scannerJson(model)},
               {"platform", {{"kind", toString(spec.platform)}, {"speed_mps", motion.speed}, {"height_m", motion.height}}},
               {"day", spec.day},
               {"foliage_factor", decimal(state.foliage_factor)},
               {"changes_since_day0", state.changes.size()},
               {"route", spec.route_description},
               {"length_m", rs.length},
               {"frame_stride", spec.frame_stride},
               {"scan_rate_hz", 1.0 / (period * spec.frame_stride)},
               {"scans", writer.getScans()},
               {"points", writer.getPoints()},
               {"fields", config_.point_times ? json::array({"x", "y", "z", "intensity", "t"})
                                              : json::array({"x", "y", "z", "intensity"})},
               {"point_frame", describe(config_.scan_frame)},
               {"reference_time", "first firing of the frame (poses.txt and times.txt refer to it)"},
               {"time_origin_s", time_origin}};
    if (config_.point_times) rj["t_field"] = "seconds after the reference time";
    writer.finish(rj.dump(2) + "\n");
    rs.seconds = secondsSince(r0);
    summary.runs.push_back(rs);
    runs_json.push_back({{"name", spec.name}, {"scanner", spec.scanner}, {"platform", toString(spec.platform)},
                         {"day", spec.day}, {"scans", writer.getScans()}, {"route", spec.route_description},
                         {"directory", "runs/" + spec.name}});
    std::vector<Eigen::Vector2d> drawn;
    for (const auto& p : traj.getPositions()) drawn.push_back(p.head<2>());
    overlay.runs.emplace_back(spec.name, drawn);
    char line[256];
    std::snprintf(line, sizeof(line), "%s: %zu scans, %zu points, %.0f m, %.1f s (%.2f M rays/s)", spec.name.c_str(),
                  rs.scans, rs.points, rs.length, rs.seconds, rs.ray_seconds > 0 ? rs.rays / rs.ray_seconds / 1e6 : 0.0);
    log(line);
  }

  json aerial_json = {{"enabled", config_.aerial.enabled}};
  if (config_.aerial.enabled) {
    const AerialSpec& a = config_.aerial;
    const auto a0 = std::chrono::steady_clock::now();
    const WorldState state = world->getState(a.day);
    const ScannerModel model = ScannerModel::preset(a.scanner);
    PlatformMotion motion = PlatformMotion::preset(Platform::kDrone);
    motion.height = a.altitude;
    motion.speed = a.speed;
    const Eigen::AlignedBox2d bounds = world->getBounds();
    const Eigen::AlignedBox2d area(Eigen::Vector2d(bounds.min().array() + a.margin),
                                   Eigen::Vector2d(bounds.max().array() - a.margin));
    const LawnmowerSurvey survey = flyLawnmower(*world, area, a.line_spacing, motion,
                                                hashKeys(config_.world.seed, kKeyAerialMotion));
    LidarSimulator sim(scene, model, hashKeys(config_.world.seed, kKeyAerialRays));
    sim.setFoliageFactor(state.foliage_factor);
    sim.setPointFrame(PointFrame::kMap);
    sim.setTraversalMode(config_.traversal_mode);
    sim.setThreads(config_.threads);
    TiledMapWriter tiles(dir + "/aerial", dir + "/truth/aerial_labels", bounds, a.tile_size);
    summary.aerial.name = "aerial";
    summary.aerial.length = survey.trajectory.length();
    FrameLoop loop(scene, state, sim, config_.chunk_length, summary);
    loop.run(survey.trajectory, a.frame_stride, summary.aerial, progress_, "aerial",
             [&](const Scan& scan) { tiles.add(scan.points); });
    tiles.finish();
    summary.aerial_tiles = tiles.getTiles();
    summary.aerial.seconds = secondsSince(a0);
    overlay.flight_lines = survey.lines;
    overlay.swath_half_width = std::min(0.5 * a.line_spacing + 20.0, 0.8 * model.range_max);
    aerial_json = {{"enabled", true},
                   {"scanner", scannerJson(model)},
                   {"platform", {{"kind", "drone"}, {"speed_mps", a.speed}, {"altitude_above_canopy_m", a.altitude}}},
                   {"pattern", "lawnmower, east-west lines"},
                   {"line_spacing_m", a.line_spacing},
                   {"frame_stride", a.frame_stride},
                   {"day", a.day},
                   {"foliage_factor", decimal(state.foliage_factor)},
                   {"tile_size_m", a.tile_size},
                   {"tiles", tiles.getTiles()},
                   {"points", tiles.getPoints()},
                   {"point_frame", "map frame (each firing georeferenced with its true pose)"},
                   {"tile_list", "aerial/tiles.csv"},
                   {"labels", "truth/aerial_labels/tile_<i>_<j>.labels"}};
    char line[256];
    std::snprintf(line, sizeof(line), "aerial: %zu tiles, %zu points, %.1f s (%.2f M rays/s)", tiles.getTiles(),
                  tiles.getPoints(), summary.aerial.seconds,
                  summary.aerial.ray_seconds > 0 ? summary.aerial.rays / summary.aerial.ray_seconds / 1e6 : 0.0);
    log(line);
  }

  io::writeFileAtomically(dir + "/world.png", renderWorldPng(*world, world->getState(0), overlay));

  json materials = json::array();
  for (int m = 0; m < static_cast<int>(Material::kCount); ++m) {
    const auto& p = materialProperties(static_cast<Material>(m));
    materials.push_back({{"code", m}, {"name", p.name}, {"ground", p.ground}, {"volume", p.extinction > 0}});
  }
  json regions = json::array();
  for (const auto& r : world->getTestRegions())
    regions.push_back({r.min().x(), r.min().y(), r.max().x(), r.max().y()});
  json days_json = json::array();
  for (int d : std::set<int>(days.begin(), days.end())) {
    const WorldState s = world->getState(d);
    days_json.push_back({{"day", d}, {"foliage_factor", decimal(s.foliage_factor)}, {"changes", s.changes.size()}});
  }
  const WorldOptions& p = config_.world;
  json world_json = {
      {"format", "pcl_hfl simulated world"},
      {"format_version", kFormatVersion},
      {"generator", "pcl_hfl_simulate"},
      {"seed", p.seed},
      {"kind", toString(p.kind)},
      {"scale", config_.scale},
      {"size_m", {world->getTerrain().getSizeX(), world->getTerrain().getSizeY()}},
      {"map_frame", {{"origin", "south-west corner of the world"}, {"axes", "x east, y north, z up"}, {"units", "m"}}},
      {"parameters",
       {{"terrain_spacing_m", p.terrain_spacing}, {"relief_m", p.relief}, {"variants", p.variants},
        {"tree_density_per_ha", p.tree_density}, {"shrub_density_per_ha", p.shrub_density},
        {"log_density_per_ha", p.log_density}, {"gullies_per_km2", p.gullies}, {"clearings_per_km2", p.clearings},
        {"block_min_m", p.block_min}, {"block_max_m", p.block_max}, {"street_tree_spacing_m", p.street_tree_spacing},
        {"fallen_per_day", p.fallen_per_day}, {"removed_per_day", p.removed_per_day}, {"cars_moved", p.cars_moved},
        {"foliage_by_day", p.foliage_by_day}}},
      {"objects", {{"prototypes", summary.prototypes}, {"instances_day0", summary.instances},
                   {"buildings", world->getStaticMeshes().size()}}},
      {"days", days_json},
      {"runs", runs_json},
      {"aerial", aerial_json},
      {"test_regions", regions},
      {"materials", materials},
      {"truth", {{"terrain", "truth/terrain.pcd"}, {"objects", "truth/objects.csv"}, {"changes", "truth/changes.csv"},
                 {"buildings", "truth/buildings.csv"}, {"paths", "truth/paths.csv"},
                 {"test_regions", "truth/test_regions.csv"}, {"meshes", "truth/meshes/"},
                 {"scan_labels", config_.scan_labels ? "truth/scan_labels/<run>/NNNNNN.labels" : ""},
                 {"aerial_labels", config_.aerial.enabled ? "truth/aerial_labels/tile_<i>_<j>.labels" : ""}}}};
  io::writeFileAtomically(dir + "/world.json", world_json.dump(2) + "\n");

  if (config_.realism) {
    t0 = std::chrono::steady_clock::now();
    const RealismFigures figures = RealismCheck().compute(dir);
    io::writeFileAtomically(dir + "/realism.json", figures.toJson());
    summary.realism_text = figures.toText();
    summary.realism_seconds = secondsSince(t0);
  }

  if (config_.pictures) writePictures(dir);

  // Into place: an overwritten world is moved aside first and removed only once the new one is there.
  const std::string old = target.string() + ".old." + std::to_string(::getpid());
  const bool replacing = fs::exists(target);
  if (replacing) {
    fs::rename(target, old, ec);
    if (ec) throw IOError("cannot move '" + target.string() + "' aside: " + ec.message());
  }
  fs::rename(dir, target, ec);
  if (ec) {
    if (replacing) fs::rename(old, target);
    throw IOError("cannot rename '" + dir + "' to '" + target.string() + "': " + ec.message());
  }
  staging.commit();
  if (replacing) fs::remove_all(old, ec);
  summary.total_seconds = secondsSince(t_start);
  return summary;
}

}  // namespace simulation
}  // namespace pcl_hfl
