// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file sequence.h A lidar sequence (clouds, each with a pose and a time) and the public layouts it is read from and
 *  written to: one abstraction, so that every layout feeds the same submap generation, manifests and pickles.
 *
 *  Layouts (docs/datasets.md):
 *  | layout         | clouds                                   | poses                                                  |
 *  |----------------|------------------------------------------|--------------------------------------------------------|
 *  | sequence       | `scans/NNNNNN.pcd`                       | `poses.txt` (KITTI 3x4 map_T_sensor), `times.txt` (s)  |
 *  | kitti          | `velodyne/NNNNNN.bin` (float32 x y z i)  | `poses.txt` (camera frame, corrected by `calib.txt` Tr), `times.txt` |
 *  | wild-places    | `Clouds/<time>.pcd`                      | `poses*.csv`: timestamp,x,y,z,qx,qy,qz,qw              |
 *  | pointnetvlad   | `pointcloud_20m_10overlap/<µs>.bin` (float64 x y z) | `pointcloud_locations_20m_10overlap.csv`: timestamp,northing,easting |
 *  `sequence` is also the simulator's run layout and the MulRan/HKU keyframe samples (with `optimized_poses.txt`).
 *  CS-Wild-Places is a folder per forest of wild-places runs (readForest). */
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace datasets {

enum class SequenceLayout { kSequence, kKitti, kWildPlaces, kPointNetVlad };

/** "sequence", "kitti", "wild-places", "pointnetvlad" (also "mulran" = sequence). \throws InvalidInputError. */
SequenceLayout parseSequenceLayout(const std::string& name);
std::string toString(SequenceLayout layout);

/** How cloud files are encoded. */
enum class CloudEncoding {
  kPcd,             ///< any PCD the reader takes
  kFloat32XYZI,     ///< KITTI / MulRan `.bin`: float32 x y z intensity records
  kFloat64XYZ,      ///< PointNetVLAD `.bin`: float64 x y z records
};

/** Reads a cloud file of the given encoding (PCDs of UTM size are re-centred, see io::loadPointsPCD).
 *  \throws IOError, FormatError. */
io::LoadedCloud loadCloud(const std::string& path, CloudEncoding encoding);

/** Writes \p points (in the frame of the file) atomically, with \p fields: a PCD takes every field
 *  (io::writePointsPCD), x y z i records take the intensity (0 without one), x y z records none.
 *  \throws IOError, InvalidInputError (a field the encoding cannot hold, a field's count). */
void writeCloud(const std::string& path, const PointMatrix& points, CloudEncoding encoding,
                const io::PcdPointFields& fields = {});

struct SequenceFrame {
  std::string file;                                          ///< cloud path
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();    ///< map_T_cloud
  double time = std::numeric_limits<double>::quiet_NaN();    ///< seconds; NaN = unknown
};

/** The manifest entry of a frame: file, position, time, run, and the orientation when \p with_orientation. */
ManifestEntry toManifestEntry(const SequenceFrame& frame, const std::string& run, bool with_orientation = true);

struct Sequence {
  using Ptr = std::shared_ptr<Sequence>;

  std::string name;  ///< the run
  CloudEncoding encoding = CloudEncoding::kPcd;
  bool has_orientation = true;  ///< false where the layout stores positions only (PointNetVLAD)
  bool has_poses = true;        ///< false when read without a pose file (LayoutOptions::poses_optional): identity
  std::vector<SequenceFrame> frames;

  std::size_t size() const { return frames.size(); }
  io::LoadedCloud loadFrame(std::size_t i) const { return loadCloud(frames[i].file, encoding); }
  /** One manifest entry per frame: file, position, orientation (if any), time, run = name. */
  DatasetManifest toManifest() const;
};

/** File names inside a layout; empty = the layout's default (see the table above; wild-places takes the first of
 *  poses_fixed.csv, poses_aligned.csv, poses.csv that exists). */
struct LayoutOptions {
  std::string clouds_dir;
  std::string poses_file;
  std::string times_file;   ///< sequence / kitti
  std::string calib_file;   ///< kitti; applied when it exists
  /** sequence / kitti: without the pose file, read the clouds from 000000 on with identity poses (and the times, if
   *  any) instead of failing; Sequence::has_poses says which happened. */
  bool poses_optional = false;
};

/** Reads the sequence in \p dir (named after the folder unless \p name is given). wild-places clouds are matched to
 *  the pose rows by the time in their file name (within 1 ms); clouds without a pose are skipped.
 *  \throws IOError, FormatError naming the file and line, InvalidInputError for missing clouds. */
/** Reads a KITTI pose file: one row-major 3x4 map_T_sensor per line, blank lines skipped. Text poses carry ~6 digits,
 *  so each rotation is replaced by the nearest rotation (SVD). \throws IOError, FormatError naming file:line. */
std::vector<Eigen::Isometry3d> readKittiPoses(const std::string& path);

/** Reads a times file (times.txt): one time in seconds per line, blank lines skipped. \throws IOError, FormatError
 *  naming file:line. */
std::vector<double> readTimes(const std::string& path);

/** A pose at a time: one line of a TUM trajectory. */
struct TimedPose {
  double time = 0.0;                                        ///< seconds
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();   ///< map_T_sensor
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

/** Reads a TUM trajectory: `time tx ty tz qx qy qz qw` per line (spaces or commas), '#' comments and blank lines
 *  skipped; quaternions must have unit norm to 1e-3 and are normalized. \throws IOError, FormatError naming
 *  file:line. */
std::vector<TimedPose, Eigen::aligned_allocator<TimedPose>> readTumPoses(const std::string& path);

Sequence readSequence(const std::string& dir, SequenceLayout layout, const LayoutOptions& options = LayoutOptions(),
                      const std::string& name = "");

/** Every wild-places run below \p forest_dir (the sub-folders holding a clouds folder), named `<forest>/<run>`, in
 *  name order: how a CS-Wild-Places forest holds its ground runs and its aerial submaps. \throws as readSequence. */
std::vector<Sequence> readForest(const std::string& forest_dir, const LayoutOptions& options = LayoutOptions());

/** Writes a sequence in a layout, one cloud at a time (nothing but the pose table is kept), and the pose/time
 *  files in finish(): the one writer of these layouts (the simulator's runs are written through it). Clouds are
 *  named by index (sequence, kitti: NNNNNN), by time (wild-places: %.6f s; pointnetvlad: integer µs). Poses and
 *  times are written with 17 significant digits, so they read back as the same doubles (KITTI rotations to within
 *  the nearest-rotation step of readKittiPoses). Destroying an unfinished writer leaves the clouds written so far
 *  but no pose file. */
class SequenceWriter {
 public:
  /** \throws IOError if \p dir cannot be created. */
  SequenceWriter(const std::string& dir, SequenceLayout layout, const LayoutOptions& options = LayoutOptions());
  /** \p points in the cloud's own frame, with \p fields (see writeCloud); \p pose its map_T_cloud.
   *  \throws IOError, InvalidInputError (a time-named layout without a time, fields the layout cannot hold).
   *  \return the cloud's path. */
  std::string add(const PointMatrix& points, const Eigen::Isometry3d& pose, double time,
                  const io::PcdPointFields& fields = {});
  /** \throws IOError. */
  void finish();

 private:
  std::string dir_, clouds_dir_, poses_file_, times_file_;
  SequenceLayout layout_;
  std::string poses_, times_;
  std::size_t count_ = 0;
};

}  // namespace datasets
}  // namespace pcl_hfl
