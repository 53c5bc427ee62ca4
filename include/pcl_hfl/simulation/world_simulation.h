// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file world_simulation.h One world, end to end: generate it from a seed, scan every planned ground run and the
 *  aerial survey, and write it all in the real-data layouts (see docs/simulator.md): world.json, runs/<run>/{scans,
 *  poses.txt, times.txt, run.json}, aerial/tile_<i>_<j>.pcd + tiles.csv, truth/, world.png and realism.json. The
 *  output is staged in a sibling directory and renamed into place at the end, so a failed run leaves nothing
 *  half-written; the same configuration gives the same bytes at any thread count. */
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <pcl_hfl/simulation/embree_scene.h>
#include <pcl_hfl/simulation/lidar_simulator.h>
#include <pcl_hfl/simulation/traversal_planner.h>
#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

struct SimulationOptions {
  std::string scale = "tiny";  ///< preset name recorded in world.json ("custom" once edited by hand)
  WorldOptions world;
  TraversalOptions traversal;
  AerialSpec aerial;
  PointFrame scan_frame = PointFrame::kRaw;  ///< ground scans: raw (not deskewed) by default, as drivers give them
  bool point_times = false;                  ///< add the per-point time offset field `t` to ground scans
  bool scan_labels = true;                   ///< per-point material codes of ground scans in truth/scan_labels/
  bool realism = true;                       ///< compute realism.json after scanning
  bool pictures = false;                     ///< extra pictures in pictures/ (a scan, a submap pair, a tile)
  int threads = 0;                           ///< 0 = pcl_hfl::getNumThreads() (ray casting) / all cores (BVH builds)
  TraversalMode traversal_mode = TraversalMode::kSingle;
  double chunk_length = 150.0;  ///< metres of trajectory covered by one scene region (plus the sensor's reach)

  /** "tiny" (250 m, two short runs, seconds to a minute) or "standard" (800 m, three runs, minutes).
   *  \throws InvalidInputError for other names. */
  static SimulationOptions preset(const std::string& scale, WorldKind kind, std::uint64_t seed);
};

struct RunSummary {
  std::string name;
  std::size_t scans = 0, points = 0, pulses = 0, rays = 0;
  double length = 0.0, seconds = 0.0, ray_seconds = 0.0;
};

struct SimulationSummary {
  std::size_t prototypes = 0, instances = 0, unique_triangles_max = 0, instanced_triangles_max = 0;
  std::vector<RunSummary> runs;
  RunSummary aerial;
  std::size_t aerial_tiles = 0;
  std::size_t scene_builds = 0;
  double world_seconds = 0.0, prototype_bvh_seconds = 0.0, scene_build_seconds = 0.0, realism_seconds = 0.0;
  double total_seconds = 0.0;
  std::string realism_text;  ///< the realism figures as printed
  /** Ray queries per second of scanning time (ray casting and return processing, all threads). */
  double raysPerSecond() const;
};

class WorldSimulation {
 public:
  using ProgressCallback = std::function<void(const std::string& stage, std::size_t done, std::size_t total)>;
  using LogCallback = std::function<void(const std::string& line)>;

  /** \throws InvalidInputError for unusable settings (checked before anything is written). */
  explicit WorldSimulation(const SimulationOptions& config);
  void setProgressCallback(ProgressCallback callback) { progress_ = std::move(callback); }
  void setLogCallback(LogCallback callback) { log_ = std::move(callback); }
  const SimulationOptions& getOptions() const { return config_; }

  /** Writes the world to \p out_dir. \throws InvalidInputError if it exists and \p overwrite is false; IOError on
   *  write failures (nothing is left behind then). */
  SimulationSummary run(const std::string& out_dir, bool overwrite = false);

 private:
  void log(const std::string& line) const;
  SimulationOptions config_;
  ProgressCallback progress_;
  LogCallback log_;
};

}  // namespace simulation
}  // namespace pcl_hfl
