// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file realism_check.h The realism figures printed with every simulated world and kept in realism.json: points
 *  per scan and per 30 m submap, how ground-scan density falls with range, and the overlaps that make cross-source
 *  place recognition possible (or hard): the fraction of ground-submap points with an aerial point within 1 m, and
 *  the same between two ground runs at the same place. Computed from the written files (so it checks them too), on
 *  submaps aggregated from scans around a pose, with ground taken from the true terrain (a stand-in for CSF); the
 *  1 m neighbour questions are answered exactly with a hash grid of 1 m cells. */
#include <string>
#include <vector>

namespace pcl_hfl {
namespace simulation {

struct RealismOptions {
  double submap_radius = 30.0;   ///< horizontal crop radius, metres (CS-Wild-Places: 30 m)
  double window = 2.0;           ///< seconds of scans aggregated per ground submap (CS-Wild-Places: 2 s)
  double submap_spacing = 2.0;   ///< seconds between ground submaps (CS-Wild-Places: 0.5 Hz)
  std::size_t max_submaps = 24;  ///< per run, evenly spread (bounds the time on large worlds)
  double overlap_distance = 1.0; ///< metres
  double voxel = 0.8;            ///< metres, for the post-processing point counts
  double ground_height = 0.5;    ///< points within this height of the terrain are ground
  double revisit_distance = 5.0; ///< metres from a submap centre to the other run's nearest pose to pair them
  double range_bin = 10.0;       ///< metres per bin of the density-by-range profile
};

struct RealismFigures {
  struct Run {
    std::string name;
    std::size_t scans = 0, submaps = 0;
    double points_per_scan = 0.0;
    double submap_points = 0.0;          ///< raw points in a 30 m, 2 s submap
    double submap_voxels_nonground = 0.0;  ///< after ground removal and 0.8 m voxels
    std::vector<double> density_by_range;  ///< points per m^2 per scan, per range bin
    double overlap_aerial = 0.0, overlap_aerial_nonground = 0.0;  ///< fractions (NaN without aerial data)
  };
  struct Pair {
    std::string a, b;
    std::size_t submaps = 0;
    double overlap = 0.0, overlap_nonground = 0.0;
  };
  std::vector<Run> runs;
  std::vector<Pair> pairs;
  std::size_t aerial_points = 0;
  double aerial_density = 0.0;  ///< points per m^2 over the tiles
  double aerial_submap_points = 0.0, aerial_submap_voxels_nonground = 0.0;
  double range_bin = 10.0;

  std::string toText() const;
  std::string toJson() const;
};

class RealismCheck {
 public:
  RealismCheck() = default;
  explicit RealismCheck(const RealismOptions& options) : options_(options) {}
  void setOptions(const RealismOptions& options) { options_ = options; }
  const RealismOptions& getOptions() const { return options_; }

  /** Reads \p world_dir (runs/, aerial/, truth/terrain.pcd). \throws IOError or FormatError on unreadable files. */
  RealismFigures compute(const std::string& world_dir) const;

 private:
  RealismOptions options_;
};

}  // namespace simulation
}  // namespace pcl_hfl
