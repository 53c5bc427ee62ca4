// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/dataset_manifest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <unordered_map>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/csv.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace datasets {
namespace {

std::string directoryOf(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
}

}  // namespace

DatasetManifest DatasetManifest::fromCsv(const std::string& path) {
  return io::guardReader(path, [&] {
    const std::string base = directoryOf(path);
    // file,x,y[,z] without a header; a first line holding a field "file" is a header that may order and add columns.
    io::CsvColumns columns({"file", "x", "y", "z", "run", "split", "time", "qx", "qy", "qz", "qw"},
                           {"file", "x", "y", "z"}, {"file", "x", "y"});
    bool header_allowed = true, orientation_columns = false;
    DatasetManifest m;
    io::forEachCsvRow(path, [&](const std::vector<std::string>& fields, const std::string& where) {
      const bool header = header_allowed && std::find(fields.begin(), fields.end(), "file") != fields.end();
      header_allowed = false;
      if (header) {
        columns.setHeader(fields, where);
        orientation_columns = io::hasQuaternionColumns(fields, where);
        return;
      }
      columns.checkRow(fields, where);
      ManifestEntry e;
      const std::string& file = columns.field(fields, "file");
      if (file.empty()) throw FormatError(where + ": empty file name");
      e.file = file[0] == '/' ? file : base + file;
      e.x = io::parseFiniteNumber(columns.field(fields, "x"), where, "x");
      e.y = io::parseFiniteNumber(columns.field(fields, "y"), where, "y");
      if (!columns.field(fields, "z").empty()) {
        e.z = io::parseFiniteNumber(columns.field(fields, "z"), where, "z");
        e.has_z = true;
      }
      e.run = columns.field(fields, "run");
      if (!columns.field(fields, "split").empty()) e.split = columns.field(fields, "split");
      if (!columns.field(fields, "time").empty()) e.time = io::parseFiniteNumber(columns.field(fields, "time"), where, "time");
      double q[4];
      if (orientation_columns && io::parseQuaternion(columns, fields, where, q)) {
        e.qx = q[0], e.qy = q[1], e.qz = q[2], e.qw = q[3];
        e.has_orientation = true;
      }
      m.entries.push_back(std::move(e));
    });
    if (m.entries.empty()) throw FormatError("manifest '" + path + "' lists no cloud");
    return m;
  });
}

void DatasetManifest::writeCsv(const std::string& path) const {
  const bool times = std::any_of(entries.begin(), entries.end(), [](const ManifestEntry& e) { return std::isfinite(e.time); });
  const bool orientations = std::any_of(entries.begin(), entries.end(), [](const ManifestEntry& e) { return e.has_orientation; });
  std::ostringstream out;
  out.precision(12);
  out << "file,x,y,z,run,split" << (times ? ",time" : "") << (orientations ? ",qx,qy,qz,qw" : "") << "\n";
  for (const auto& e : entries) {
    out << e.file << "," << e.x << "," << e.y << ",";
    if (e.has_z) out << e.z;
    out << "," << e.run << "," << e.split;
    if (times) {
      out << ",";
      if (std::isfinite(e.time)) out << std::setprecision(17) << e.time << std::setprecision(12);
    }
    if (orientations) {
      out << ",";
      if (e.has_orientation) out << e.qx << "," << e.qy << "," << e.qz << "," << e.qw;
      else out << ",,,";
    }
    out << "\n";
  }
  io::writeFileAtomically(path, out.str());
}

std::vector<ManifestEntry> DatasetManifest::split(const std::string& name) const {
  std::vector<ManifestEntry> out;
  for (const auto& e : entries)
    if (e.split == name) out.push_back(e);
  return out;
}

DatasetManifest manifestFromKittiPoses(const std::string& dir, const std::string& poses, const std::string& run,
                                       double val_begin, double val_end) {
  if (!(val_begin >= 0.0 && val_begin <= val_end && val_end <= 1.0))
    throw InvalidInputError("validation stretch [" + std::to_string(val_begin) + ", " + std::to_string(val_end) +
                            ") is not inside [0, 1]");
  LayoutOptions layout;
  layout.poses_file = poses;
  DatasetManifest m = readSequence(dir, SequenceLayout::kSequence, layout).toManifest();
  const double n = static_cast<double>(m.entries.size());
  for (std::size_t i = 0; i < m.entries.size(); ++i) {
    m.entries[i].run = run;
    const auto k = static_cast<long long>(i);
    if (k >= std::llround(val_begin * n) && k < std::llround(val_end * n)) m.entries[i].split = "val";
  }
  return m;
}

TrainingTuples buildTuples(const std::vector<ManifestEntry>& entries, const TupleOptions& o) {
  if (!(o.positive_distance > 0.0) || !(o.negative_distance >= o.positive_distance))
    throw InvalidInputError("tuple distances need 0 < positive (" + std::to_string(o.positive_distance) +
                            ") <= negative (" + std::to_string(o.negative_distance) + ")");
  // A grid of negative_distance cells: every non-negative of an element lies in its 3x3 cell block.
  const double cell = o.negative_distance;
  // Packed as unsigned: shifting a negative cell index is undefined (UBSan found it in the tests). A key may stand
  // for several cells far apart; the distance test below is exact, so that only adds candidates.
  auto key = [&](long long cx, long long cy) {
    return (static_cast<unsigned long long>(cx) << 32) ^ (static_cast<unsigned long long>(cy) & 0xffffffffULL);
  };
  // Clamped before the conversion (a double beyond long long's range is undefined to convert); monotone, so
  // neighbouring cells stay neighbours or become one.
  auto cellOf = [&](double v) { return static_cast<long long>(std::clamp(std::floor(v / cell), -1e15, 1e15)); };
  std::unordered_map<unsigned long long, std::vector<int>> grid;
  std::vector<std::pair<long long, long long>> cells(entries.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    cells[i] = {cellOf(entries[i].x), cellOf(entries[i].y)};
    grid[key(cells[i].first, cells[i].second)].push_back(static_cast<int>(i));
  }
  TrainingTuples t;
  t.positives.resize(entries.size());
  t.non_negatives.resize(entries.size());
  const double p2 = o.positive_distance * o.positive_distance, n2 = o.negative_distance * o.negative_distance;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    for (long long dx = -1; dx <= 1; ++dx)
      for (long long dy = -1; dy <= 1; ++dy) {
        const auto it = grid.find(key(cells[i].first + dx, cells[i].second + dy));
        if (it == grid.end()) continue;
        for (int j : it->second) {
          const double ex = entries[i].x - entries[j].x, ey = entries[i].y - entries[j].y, d2 = ex * ex + ey * ey;
          if (d2 >= n2) continue;
          t.non_negatives[i].push_back(j);
          const bool same_run = entries[i].run == entries[j].run;
          if (static_cast<std::size_t>(j) != i && d2 < p2 && !(o.skip_same_run && same_run))
            t.positives[i].push_back(j);
        }
      }
    std::sort(t.positives[i].begin(), t.positives[i].end());
    std::sort(t.non_negatives[i].begin(), t.non_negatives[i].end());
  }
  return t;
}

}  // namespace datasets
}  // namespace pcl_hfl
