// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file positions.h Where each named submap was taken, read from a CSV; used by the index and the evaluation. */
#include <limits>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace retrieval {

/** A metric position (e.g. UTM easting/northing). z is optional. */
struct Position {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  bool has_z = false;
};

/** One CSV row: the descriptor name, its position, and the optional evaluation columns. */
struct PositionRecord {
  std::string name;
  Position position;
  std::string run;                                          ///< sequence/run id (same-run exclusion, pairs)
  double time = std::numeric_limits<double>::quiet_NaN();  ///< timestamp in seconds (temporal exclusion)
  std::string location;                                     ///< evaluation split, e.g. "Karawatha"
};

/** Reads `name,x,y[,z]` lines. A first line whose first field is "name" is a header and may name further columns
 *  in any order: `name,x,y,z,run,time,location` (only name, x, y are required). Blank lines and lines starting
 *  with '#' are skipped. \throws IOError, FormatError naming "file:line" for malformed rows or duplicate names. */
std::vector<PositionRecord> readPositionsCsv(const std::string& path);

}  // namespace retrieval
}  // namespace pcl_hfl
