// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file dataset_manifest.h The training dataset: a CSV manifest of clouds with their positions, and the training
 *  tuples (positives / non-negatives by distance) that the batch sampler and the loss use (spec §5.1, §6).
 *
 * Manifest format (docs/training.md, docs/datasets.md): one cloud per line, `file,x,y[,z][,run][,split]`. A first
 * line holding a field `file` is a header and may list the columns in any order (required: file, x, y; optional
 * also `time` in seconds and the orientation `qx,qy,qz,qw`, all four or none, which submap manifests carry).
 * Relative file paths are relative to the manifest's directory. `split` is `train` (the default), `val` or anything
 * else (ignored by training, e.g. `test`). Blank lines and lines starting with '#' are skipped.
 */
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace datasets {

struct ManifestEntry {
  std::string file;   ///< absolute, or relative to the working directory once loaded
  double x = 0.0, y = 0.0, z = 0.0;
  bool has_z = false;
  std::string run;    ///< sequence id (same-run exclusion); empty = one run
  std::string split = "train";
  double time = std::numeric_limits<double>::quiet_NaN();  ///< seconds; NaN = unknown
  /** Orientation of the cloud's frame in the map (unit quaternion x, y, z, w), with (x, y, z) its position. */
  double qx = 0.0, qy = 0.0, qz = 0.0, qw = 1.0;
  bool has_orientation = false;
};

struct DatasetManifest {
  using Ptr = std::shared_ptr<DatasetManifest>;
  using ConstPtr = std::shared_ptr<const DatasetManifest>;

  std::vector<ManifestEntry> entries;

  /** \throws IOError if unreadable, FormatError naming "file:line" for malformed rows or unknown columns. */
  static DatasetManifest fromCsv(const std::string& path);
  /** Writes a header and every entry (paths as stored); `time` and `qx,qy,qz,qw` columns only when some entry has
   *  them. Atomic. \throws IOError. */
  void writeCsv(const std::string& path) const;
  /** The entries of one split, in manifest order. */
  std::vector<ManifestEntry> split(const std::string& name) const;
};

/** Manifest of a KITTI-pose dataset: `<dir>/scans/NNNNNN.pcd` with line NNNNNN of `<dir>/<poses>` (3x4 row-major
 *  world_T_sensor); the position is the translation. Entries whose index falls in [val_begin, val_end) of the
 *  drive (fractions of the keyframe count, e.g. 0.4 and 0.6: a contiguous stretch) get split `val`, the others
 *  `train`. \throws IOError / FormatError naming the pose file and line, InvalidInputError for a bad range or a
 *  missing scan. */
DatasetManifest manifestFromKittiPoses(const std::string& dir, const std::string& poses = "optimized_poses.txt",
                                       const std::string& run = "", double val_begin = 0.0, double val_end = 0.0);

struct TupleOptions {
  double positive_distance = 15.0;  ///< positives lie closer than this (2-D x, y distance, metres)
  double negative_distance = 60.0;  ///< negatives lie at least this far; in between is ignored
  /** Positives must come from another run (revisits only); same-run neighbours are then neither. */
  bool skip_same_run = false;
};

/** Per element of a list of entries: its positives (never itself) and non-negatives (itself included), sorted. */
struct TrainingTuples {
  std::vector<std::vector<int>> positives;
  std::vector<std::vector<int>> non_negatives;
  std::size_t size() const { return positives.size(); }
};

/** \throws InvalidInputError if negative_distance < positive_distance or a distance is not positive. */
TrainingTuples buildTuples(const std::vector<ManifestEntry>& entries, const TupleOptions& options);

}  // namespace datasets
}  // namespace pcl_hfl
