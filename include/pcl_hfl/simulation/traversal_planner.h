// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file traversal_planner.h Which runs a world gets: ground runs that revisit the same places on different paths,
 *  in both directions and on different days (so changes and seasons come between them), and the aerial survey.
 *  Routes follow the world's trails (forest) or streets (urban). */
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/simulation/platform_motion.h>
#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

struct RunSpec {
  std::string name;
  std::string scanner = "vlp16";  ///< a ScannerModel preset
  Platform platform = Platform::kHandheld;
  std::vector<Eigen::Vector2d> route;  ///< map-frame polyline
  std::string route_description;       ///< e.g. "loop 0-150 m forward"
  int day = 0;
  int frame_stride = 1;  ///< simulate and write every k-th sensor frame (1 = all)
};

struct AerialSpec {
  bool enabled = true;
  std::string scanner = "aerial_vlp32c";
  double altitude = 60.0;      ///< metres above the canopy / roofs
  double line_spacing = 70.0;  ///< metres between flight lines
  double speed = 8.0;          ///< m/s
  int frame_stride = 1;        ///< simulate every k-th frame (thins the point density)
  int day = 0;
  double tile_size = 200.0;    ///< metres per square tile of the written map
  double margin = 0.0;         ///< flight area inset from the world edges, metres
};

struct TraversalOptions {
  int runs = 4;                   ///< ground runs
  double max_route_length = 1500; ///< metres per run
  int frame_stride = 1;
  /** Scanner/platform per run, cycled; empty = the kind's default rotation (forest: the spinning handheld VLP-16 of
   *  Wild-Places twice, backpack VLP-32C, handheld Livox; urban: vehicle VLP-32C twice, VLP-16, Livox). */
  std::vector<std::pair<std::string, Platform>> sensors;
};

/** Plans ground runs over \p world: run 0 and 1 cover the same stretch in opposite directions, later runs take
 *  other paths (cross trails, shifted blocks) that overlap the first ones; run k is on day k.
 *  \throws InvalidInputError if the world has no paths or options are unusable. */
std::vector<RunSpec> planRuns(const World& world, const TraversalOptions& options);

}  // namespace simulation
}  // namespace pcl_hfl
