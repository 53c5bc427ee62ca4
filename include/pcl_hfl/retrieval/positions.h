// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file positions.h Where each named submap was taken (a position, or a full 6-DoF pose), read from a CSV; used by
 *  the index, the evaluation and localisation against a map. */
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace pcl_hfl {
namespace retrieval {

/** A metric position (e.g. UTM easting/northing), z optional, and optionally the orientation of the entry's frame
 *  in the map: then it is the full pose world_T_entry (a verified match turns it into the query's map-frame pose). */
struct Position {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  bool has_z = false;
  double qx = 0.0, qy = 0.0, qz = 0.0, qw = 1.0;  ///< unit quaternion; meaningful only with has_orientation
  bool has_orientation = false;                   ///< implies has_z
};

/** world_T_entry of a position with an orientation. \throws InvalidInputError without one. */
Eigen::Isometry3d toIsometry(const Position& p);
/** The full pose (has_z, has_orientation) of a rigid transform. */
Position positionFromPose(const Eigen::Isometry3d& world_T_entry);
/** Checks a position before it is stored: finite values; with an orientation, z and a quaternion of non-zero norm,
 *  which is normalized (text carries a few digits). \throws InvalidInputError naming what is wrong. */
Position validatedPosition(const Position& p);

/** One CSV row: the descriptor name, its position, and the optional evaluation columns. */
struct PositionRecord {
  std::string name;
  Position position;
  std::string run;                                          ///< sequence/run id (same-run exclusion, pairs)
  double time = std::numeric_limits<double>::quiet_NaN();  ///< timestamp in seconds (temporal exclusion)
  std::string location;                                     ///< evaluation split, e.g. "Karawatha"
};

/** Reads `name,x,y[,z]` lines. A first line whose first field is "name" is a header and may name further columns
 *  in any order: `name,x,y,z,qx,qy,qz,qw,run,time,location` (only name, x, y are required; the orientation columns
 *  come all four together, with z, and make each row a full pose world_T_entry). Blank lines and lines starting
 *  with '#' are skipped. \throws IOError, FormatError naming "file:line" for malformed rows or duplicate names. */
std::vector<PositionRecord> readPositionsCsv(const std::string& path);

/** The one writer of the layout readPositionsCsv reads: header `name,x,y,z` (plus `qx,qy,qz,qw` when some record has
 *  an orientation), 17 significant digits so every value reads back the same. */
std::string positionsCsvText(const std::vector<PositionRecord>& records);

}  // namespace retrieval
}  // namespace pcl_hfl
