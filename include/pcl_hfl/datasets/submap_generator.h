// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file submap_generator.h Submaps the CS-Wild-Places way (spec §7) from any sequence or map: ground submaps that
 *  aggregate a sequence's scans around sample times, aerial submaps on a grid over a tiled map; each cut to a
 *  horizontal radius in its own frame, CSF ground removal, a minimum point count, Open3D voxels, the count again.
 *  Streams its input, runs submaps in parallel, resumes, writes atomically, lists every submap with its pose.
 *
 *  Output folder: `clouds/<name>.pcd` (binary x y z, submap frame) and `submaps.csv`, a manifest
 *  (dataset_manifest.h) with each submap's pose: x, y, z and qx, qy, qz, qw of map_T_submap, its time and run. */
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/regions.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/filters/cloth_simulation.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace datasets {

/** The per-submap pipeline, in this order. Defaults: the paper's. */
struct SubmapProcessing {
  double radius = 30.0;  ///< keep points within this horizontal distance of the submap origin (submap frame, m)
  bool remove_ground = true;
  ClothSimulationOptions csf = ClothSimulationOptions::hotFormerLoc();
  std::size_t min_points = 4096;  ///< dropped below this after the ground removal and again after the voxels
  double voxel_size = 0.8;        ///< Open3D voxel_down_sample leaf (m); 0 = none
  bool pointnetvlad_normalize = false;  ///< spec §7 step 6 after the voxels (the stored points are then normalized)
};

enum class SubmapStatus { kWritten, kExisting, kEmpty, kTooFewAfterGround, kTooFewAfterVoxels };

/** The pipeline on one cloud in its submap frame: crop, [CSF], count, [voxels], [normalize], count. Returns the
 *  kept points; empty with *status saying why when the submap is dropped. \throws InvalidInputError for bad
 *  parameters. */
PointMatrix processSubmap(const PointMatrix& local, const SubmapProcessing& processing, SubmapStatus* status);

/** Where ground submaps are taken along a sequence; exactly one of the three samplings is used (every_frame,
 *  then every_metres, then rate_hz). */
struct GroundSampling {
  double rate_hz = 0.5;       ///< one submap per 1/rate seconds of sequence time (the first frame at or after)
  double every_metres = 0.0;  ///< > 0: one submap per so many metres of trajectory (3-D path length)
  bool every_frame = false;   ///< one submap per frame (keyframe sequences)
  double window = 1.0;        ///< aggregate the frames within ±window/2 seconds of the sample frame
  int window_frames = -1;     ///< >= 0: aggregate ±window_frames frames instead (times unknown or placeholders)
};

/** The aerial grid: centres at integer multiples of `spacing` in map coordinates, inside `regions` (or over the
 *  map's bounds when none), where the map has tiles within the radius. */
struct AerialGrid {
  double spacing = 10.0;
  std::vector<Region> regions;
};

struct SubmapReport {
  std::size_t planned = 0, written = 0, existing = 0, empty = 0, too_few_after_ground = 0, too_few_after_voxels = 0;
  std::size_t inputs_loaded = 0;      ///< scans or tiles read (each at most once)
  std::size_t peak_points_held = 0;   ///< largest number of input points in memory at once
  double seconds = 0.0;
  DatasetManifest manifest;           ///< the written and existing submaps, in plan order
};

class SubmapGenerator {
 public:
  struct Options {
    SubmapProcessing processing;
    std::string output_dir;   ///< created; gets clouds/ and submaps.csv
    std::string run;          ///< run name in the manifest (default: the sequence's name, or "aerial")
    bool resume = false;      ///< keep submaps whose cloud exists and is a valid PCD with enough points
    std::size_t batch = 0;    ///< submaps processed together (inputs loaded for them at once); 0 = 4 per thread
  };

  explicit SubmapGenerator(Options config) : config_(std::move(config)) {}

  /** Called after every batch with (submaps done, submaps planned). */
  void setProgressCallback(std::function<void(std::size_t, std::size_t)> callback) { progress_ = std::move(callback); }

  /** Ground submaps of \p sequence: the frame of the sample is the submap frame (map_T_submap = its pose).
   *  \throws InvalidInputError (no sample, times needed but missing), IOError, FormatError. */
  SubmapReport generateGround(const Sequence& sequence, const GroundSampling& sampling);

  /** Aerial submaps of \p map: submap frame = map axes at (cx, cy, 0); names `aerial_<i>_<j>` for the centre
   *  (i, j) x spacing. \throws InvalidInputError, IOError, FormatError. */
  SubmapReport generateAerial(const TiledMap& map, const AerialGrid& grid);

 private:
  Options config_;
  std::function<void(std::size_t, std::size_t)> progress_;
};

}  // namespace datasets
}  // namespace pcl_hfl
