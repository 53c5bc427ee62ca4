#include <pcl_hfl/datasets/dataset_manifest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <unordered_map>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace datasets {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) out.push_back(trim(field));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

double parseNumber(const std::string& s, const std::string& where) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw FormatError(where + ": '" + s + "' is not a finite number");
}

bool fileExists(const std::string& p) {
  std::error_code ec;
  return std::filesystem::exists(p, ec);
}

std::string directoryOf(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
}

}  // namespace

DatasetManifest DatasetManifest::fromCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read manifest '" + path + "'");
  const std::string base = directoryOf(path);
  // Column order: positional file,x,y[,z] unless a header names them.
  std::vector<std::string> columns = {"file", "x", "y", "z"};
  bool header_allowed = true;
  DatasetManifest m;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto fields = splitCsv(t);
    const std::string where = path + ":" + std::to_string(lineno);
    if (header_allowed && std::find(fields.begin(), fields.end(), "file") != fields.end()) {
      columns = fields;
      for (const auto& c : columns)
        if (c != "file" && c != "x" && c != "y" && c != "z" && c != "run" && c != "split")
          throw FormatError(where + ": unknown column '" + c + "' (expected file, x, y, z, run, split)");
      for (const char* need : {"file", "x", "y"})
        if (std::find(columns.begin(), columns.end(), need) == columns.end())
          throw FormatError(where + ": the header lacks the column '" + std::string(need) + "'");
      header_allowed = false;
      continue;
    }
    header_allowed = false;
    if (fields.size() < 3 || fields.size() > columns.size())
      throw FormatError(where + ": expected " + std::to_string(columns.size()) + " fields (file,x,y at least), got " +
                        std::to_string(fields.size()));
    ManifestEntry e;
    for (std::size_t c = 0; c < fields.size(); ++c) {
      const std::string& name = columns[c];
      if (name == "file") {
        if (fields[c].empty()) throw FormatError(where + ": empty file name");
        e.file = fields[c][0] == '/' ? fields[c] : base + fields[c];
      } else if (name == "x") {
        e.x = parseNumber(fields[c], where);
      } else if (name == "y") {
        e.y = parseNumber(fields[c], where);
      } else if (name == "z") {
        if (!fields[c].empty()) {
          e.z = parseNumber(fields[c], where);
          e.has_z = true;
        }
      } else if (name == "run") {
        e.run = fields[c];
      } else if (!fields[c].empty()) {
        e.split = fields[c];
      }
    }
    m.entries.push_back(std::move(e));
  }
  if (m.entries.empty()) throw FormatError("manifest '" + path + "' lists no cloud");
  return m;
}

void DatasetManifest::writeCsv(const std::string& path) const {
  std::ostringstream out;
  out.precision(12);
  out << "file,x,y,z,run,split\n";
  for (const auto& e : entries) {
    out << e.file << "," << e.x << "," << e.y << ",";
    if (e.has_z) out << e.z;
    out << "," << e.run << "," << e.split << "\n";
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
  const std::string root = dir.empty() || dir.back() == '/' ? dir : dir + "/";
  const std::string pose_path = root + poses;
  std::ifstream in(pose_path);
  if (!in) throw IOError("cannot read pose file '" + pose_path + "'");
  DatasetManifest m;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (trim(line).empty()) continue;
    std::istringstream ss(line);
    double v[12];
    for (double& x : v)
      if (!(ss >> x) || !std::isfinite(x))
        throw FormatError(pose_path + ":" + std::to_string(lineno) + ": expected 12 numbers (3x4 KITTI pose)");
    char name[32];
    std::snprintf(name, sizeof(name), "scans/%06zu.pcd", m.entries.size());
    ManifestEntry e;
    e.file = root + name;
    if (!fileExists(e.file)) throw InvalidInputError("pose line " + std::to_string(lineno) + ": '" + e.file + "' is missing");
    e.x = v[3];
    e.y = v[7];
    e.z = v[11];
    e.has_z = true;
    e.run = run;
    m.entries.push_back(std::move(e));
  }
  if (m.entries.empty()) throw FormatError("pose file '" + pose_path + "' holds no pose");
  const double n = static_cast<double>(m.entries.size());
  for (std::size_t i = 0; i < m.entries.size(); ++i)
    if (i >= std::llround(val_begin * n) && i < std::llround(val_end * n)) m.entries[i].split = "val";
  return m;
}

TrainingTuples buildTuples(const std::vector<ManifestEntry>& entries, const TupleOptions& o) {
  if (!(o.positive_distance > 0.0) || !(o.negative_distance >= o.positive_distance))
    throw InvalidInputError("tuple distances need 0 < positive (" + std::to_string(o.positive_distance) +
                            ") <= negative (" + std::to_string(o.negative_distance) + ")");
  // A grid of negative_distance cells: every non-negative of an element lies in its 3x3 cell block.
  const double cell = o.negative_distance;
  auto key = [&](long long cx, long long cy) { return (cx << 32) ^ (cy & 0xffffffffLL); };
  std::unordered_map<long long, std::vector<int>> grid;
  std::vector<std::pair<long long, long long>> cells(entries.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    cells[i] = {static_cast<long long>(std::floor(entries[i].x / cell)),
                static_cast<long long>(std::floor(entries[i].y / cell))};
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
