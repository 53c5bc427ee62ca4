// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/retrieval/positions.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/descriptor_file.h>

#include "io/csv.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace retrieval {

Eigen::Isometry3d toIsometry(const Position& p) {
  if (!p.has_orientation) throw InvalidInputError("a position without an orientation is not a pose");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::Quaterniond(p.qw, p.qx, p.qy, p.qz).normalized().toRotationMatrix();
  t.translation() = Eigen::Vector3d(p.x, p.y, p.z);
  return t;
}

Position positionFromPose(const Eigen::Isometry3d& world_T_entry) {
  Position p;
  const Eigen::Vector3d t = world_T_entry.translation();
  const Eigen::Quaterniond q(world_T_entry.rotation());
  p.x = t.x(), p.y = t.y(), p.z = t.z(), p.has_z = true;
  p.qx = q.x(), p.qy = q.y(), p.qz = q.z(), p.qw = q.w(), p.has_orientation = true;
  return p;
}

Position validatedPosition(const Position& p) {
  if (!std::isfinite(p.x) || !std::isfinite(p.y) || (p.has_z && !std::isfinite(p.z)))
    throw InvalidInputError("a position must be finite");
  if (!p.has_orientation) return p;
  if (!p.has_z) throw InvalidInputError("an orientation needs a z");
  const double norm = std::sqrt(p.qx * p.qx + p.qy * p.qy + p.qz * p.qz + p.qw * p.qw);
  // Text quaternions carry a few digits and are normalized; a (near) zero one is no rotation at all.
  if (!std::isfinite(norm) || norm < 1e-6) throw InvalidInputError("an orientation quaternion of norm zero");
  Position out = p;
  out.qx /= norm, out.qy /= norm, out.qz /= norm, out.qw /= norm;
  return out;
}

std::vector<PositionRecord> readPositionsCsv(const std::string& path) {
  return io::guardReader(path, [&] {
    // name,x,y[,z] without a header; a header starting with "name" may order and add columns.
    io::CsvColumns columns({"name", "x", "y", "z", "qx", "qy", "qz", "qw", "run", "time", "location"},
                           {"name", "x", "y", "z"}, {"name", "x", "y"});
    bool first = true, orientation_columns = false;
    std::vector<PositionRecord> records;
    std::unordered_set<std::string> seen;
    io::forEachCsvRow(path, [&](const std::vector<std::string>& f, const std::string& where) {
      const bool header = first && f[0] == "name";
      first = false;
      if (header) {
        columns.setHeader(f, where);
        orientation_columns = io::hasQuaternionColumns(f, where);
        return;
      }
      columns.checkRow(f, where);
      PositionRecord r;
      r.name = columns.field(f, "name");
      try {  // the names of descriptor files
        io::validateDescriptorName(r.name);
      } catch (const InvalidInputError& e) {
        throw FormatError(where + ": " + e.what());
      }
      r.position.x = io::parseFiniteNumber(columns.field(f, "x"), where, "x");
      r.position.y = io::parseFiniteNumber(columns.field(f, "y"), where, "y");
      if (!columns.field(f, "z").empty()) {
        r.position.z = io::parseFiniteNumber(columns.field(f, "z"), where, "z");
        r.position.has_z = true;
      }
      double q[4];
      if (orientation_columns && io::parseQuaternion(columns, f, where, q)) {
        r.position.qx = q[0], r.position.qy = q[1], r.position.qz = q[2], r.position.qw = q[3];
        r.position.has_orientation = true;
        try {
          r.position = validatedPosition(r.position);
        } catch (const InvalidInputError& e) {
          throw FormatError(where + ": " + e.what());
        }
      }
      r.run = columns.field(f, "run");
      if (!columns.field(f, "time").empty()) r.time = io::parseFiniteNumber(columns.field(f, "time"), where, "time");
      r.location = columns.field(f, "location");
      if (!seen.insert(r.name).second) throw FormatError(where + ": duplicate name '" + io::clipped(r.name) + "'");
      records.push_back(std::move(r));
    });
    return records;
  });
}

std::string positionsCsvText(const std::vector<PositionRecord>& records) {
  const bool orientations = std::any_of(records.begin(), records.end(),
                                        [](const PositionRecord& r) { return r.position.has_orientation; });
  std::ostringstream s;
  s.precision(17);
  s << "name,x,y,z" << (orientations ? ",qx,qy,qz,qw" : "") << '\n';
  for (const auto& r : records) {
    const Position& p = r.position;
    s << r.name << ',' << p.x << ',' << p.y << ',';
    if (p.has_z) s << p.z;
    if (p.has_orientation) s << ',' << p.qx << ',' << p.qy << ',' << p.qz << ',' << p.qw;
    else if (orientations) s << ",,,,";
    s << '\n';
  }
  return s.str();
}

}  // namespace retrieval
}  // namespace pcl_hfl
