// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file regions.h Test and validation regions in map coordinates (boxes, circles, polygons) and the split of
 *  submaps by them into training, validation, query and database sets, as the Wild-Places / CS-Wild-Places
 *  generators split theirs (spec §6). */
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/datasets/dataset_manifest.h>

namespace pcl_hfl {
namespace datasets {

/** A closed area of the x, y plane. */
class Region {
 public:
  /** "box,xmin,ymin,xmax,ymax", "circle,x,y,radius" or "polygon,x1,y1,x2,y2,x3,y3[,...]" (at least 3 vertices, in
   *  either winding). \throws InvalidInputError naming the text. */
  static Region parse(const std::string& text);
  static Region box(double xmin, double ymin, double xmax, double ymax);
  static Region polygon(std::vector<Eigen::Vector2d> vertices);
  static Region circle(double x, double y, double radius);

  /** Inside or on the boundary. */
  bool contains(double x, double y) const;
  /** 0 inside, else the distance to the region. */
  double distance(double x, double y) const;
  /** The disc of \p radius around (x, y) meets the region. */
  bool overlapsDisc(double x, double y, double radius) const { return distance(x, y) <= radius; }
  /** Bounding box: min x, min y, max x, max y. */
  Eigen::Vector4d bounds() const;
  /** The text parse() reads. */
  std::string toString() const;

 private:
  std::vector<Eigen::Vector2d> vertices_;  // polygon (boxes are polygons)
  Eigen::Vector2d centre_ = Eigen::Vector2d::Zero();
  double radius_ = -1.0;                   // >= 0: a circle
};

/** Regions of a file: one region per line in Region::parse syntax; blank lines and '#' comments skipped.
 *  \throws IOError, InvalidInputError naming "file:line". */
std::vector<Region> readRegions(const std::string& path);

struct SplitOptions {
  std::vector<Region> test_regions;  ///< queries come from inside these
  std::vector<Region> val_regions;   ///< validation clouds come from inside these
  /** Training clouds whose disc of this radius (the submap radius) meets a test or validation region are left out,
   *  so no training cloud overlaps an evaluated place. */
  double buffer = 30.0;
  /** Runs whose clouds form the database (CS-Wild-Places: the aerial run); empty = every run. */
  std::vector<std::string> database_runs;
  /** Runs whose clouds inside a test region are queries; empty = the runs not in database_runs (every run when
   *  database_runs is empty). */
  std::vector<std::string> query_runs;
  /** true: only database clouds inside a test region (Oxford); false: every cloud of the database runs (CS-Wild-Places
   *  uses all aerial submaps of the forest). */
  bool database_inside_regions = true;
};

struct DatasetSplit {
  std::vector<ManifestEntry> train;     ///< split "train"
  std::vector<ManifestEntry> val;       ///< split "val"
  std::vector<ManifestEntry> database;  ///< split "database"
  std::vector<ManifestEntry> queries;   ///< split "query"
  std::size_t excluded = 0;             ///< in no training or validation set: too close to a region
};

/** Splits \p entries (centres x, y; run) by regions. A cloud may be in train or val and also in database or queries.
 *  \throws InvalidInputError for a negative buffer. */
DatasetSplit splitByRegions(const std::vector<ManifestEntry>& entries, const SplitOptions& options);

}  // namespace datasets
}  // namespace pcl_hfl
