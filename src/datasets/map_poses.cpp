// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/map_poses.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace datasets {

namespace fs = std::filesystem;

namespace {

bool parseNumber(const std::string& s, double* value) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  *value = std::strtod(s.c_str(), &end);
  return errno == 0 && end == s.c_str() + s.size() && std::isfinite(*value);
}

std::string absoluteNormal(const std::string& path) {
  std::error_code ec;
  const fs::path p = fs::absolute(path, ec);
  return (ec ? fs::path(path) : p).lexically_normal().string();
}

// One record per name that stands for a row of the trajectory (key_of: by its frame number or time); two names of
// one row are two sequences' scans, which one trajectory cannot give.
template <typename KeyOf>
std::vector<retrieval::PositionRecord> matchByStem(const std::string& path, const std::vector<std::string>& names,
                                                   KeyOf key_of) {
  std::vector<retrieval::PositionRecord> records;
  std::map<std::size_t, std::string> taken;
  for (const auto& name : names) {
    std::size_t row = 0;
    Eigen::Isometry3d pose;
    if (!key_of(name, &row, &pose)) continue;
    const auto [it, fresh] = taken.emplace(row, name);
    if (!fresh)
      throw InvalidInputError(path + ": the names '" + it->second + "' and '" + name +
                              "' stand for the same pose (one trajectory gives the poses of one sequence)");
    retrieval::PositionRecord r;
    r.name = name;
    r.position = retrieval::positionFromPose(pose);
    records.push_back(std::move(r));
  }
  if (records.empty())
    throw InvalidInputError(path + ": no entry name stands for one of its poses (names like 000012.pcd for line 12 "
                            "of a KITTI file, 1597042001.123456.pcd for a TUM time)");
  return records;
}

}  // namespace

PoseFileFormat parsePoseFileFormat(const std::string& name) {
  if (name == "positions") return PoseFileFormat::kPositions;
  if (name == "manifest") return PoseFileFormat::kManifest;
  if (name == "kitti") return PoseFileFormat::kKitti;
  if (name == "tum") return PoseFileFormat::kTum;
  throw InvalidInputError("unknown pose file format '" + name + "' (positions, manifest, kitti, tum)");
}

const char* toString(PoseFileFormat format) {
  switch (format) {
    case PoseFileFormat::kPositions: return "positions";
    case PoseFileFormat::kManifest: return "manifest";
    case PoseFileFormat::kKitti: return "kitti";
    case PoseFileFormat::kTum: return "tum";
  }
  return "?";
}

PoseFileFormat detectPoseFileFormat(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read pose file '" + path + "'");
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos || line[b] == '#') continue;
    std::string spaced = line;
    for (char& c : spaced)
      if (c == ',') c = ' ';
    std::istringstream ss(spaced);
    std::vector<std::string> fields;
    for (std::string f; ss >> f;) fields.push_back(f);
    if (fields.empty()) return PoseFileFormat::kPositions;  // only commas: a CSV row, for its reader to judge
    for (const auto& f : fields)
      if (f == "file") return PoseFileFormat::kManifest;
    double v = 0.0;
    if (!parseNumber(fields[0], &v)) return PoseFileFormat::kPositions;  // a header "name,..." or a first name
    bool numeric = true;
    for (const auto& f : fields) numeric = numeric && parseNumber(f, &v);
    if (numeric && fields.size() == 12) return PoseFileFormat::kKitti;
    if (numeric && fields.size() == 8) return PoseFileFormat::kTum;
    // A name that is a number ("000012,x,y,z"): a positions CSV holds commas, trajectories do not need them.
    if (line.find(',') != std::string::npos) return PoseFileFormat::kPositions;
    throw FormatError(path + ":" + std::to_string(lineno) + ": not a pose file (" + std::to_string(fields.size()) +
                      " fields; KITTI has 12 numbers, TUM 8, a CSV a name or file column)");
  }
  throw FormatError("pose file '" + path + "' holds no pose");
}

std::string nameStem(const std::string& name) {
  std::string base = fs::path(name).filename().string();
  const auto dot = base.rfind('.');
  if (dot != std::string::npos && dot > 0) {
    double v = 0.0;
    // "1597042001.123456" keeps its fraction; ".pcd", ".bin", ".desc" go.
    if (!parseNumber(base.substr(dot + 1), &v)) base.resize(dot);
  }
  return base;
}

std::optional<std::size_t> frameNumberOf(const std::string& name) {
  const std::string stem = nameStem(name);
  if (stem.empty() || stem.size() > 12 || stem.find_first_not_of("0123456789") != std::string::npos) return {};
  return static_cast<std::size_t>(std::stoull(stem));
}

std::optional<double> timeOf(const std::string& name) {
  double t = 0.0;
  if (!parseNumber(nameStem(name), &t)) return {};
  return t;
}

std::vector<double> timesOfNames(const std::vector<std::string>& names, const std::string& times_file) {
  std::vector<double> table;
  if (!times_file.empty()) table = readTimes(times_file);
  std::vector<double> times;
  times.reserve(names.size());
  for (const auto& name : names) {
    if (times_file.empty()) {
      const auto t = timeOf(name);
      if (!t)
        throw InvalidInputError("'" + name + "' stands for no time: name the clouds by time, or by frame number "
                                "with a times file");
      times.push_back(*t);
      continue;
    }
    const auto frame = frameNumberOf(name);
    if (!frame || *frame >= table.size())
      throw InvalidInputError("'" + name + "' stands for no line of " + times_file + " (" +
                              std::to_string(table.size()) + " times; names like 000012.pcd for line 12)");
    times.push_back(table[*frame]);
  }
  return times;
}

std::vector<retrieval::PositionRecord> readMapPoses(const std::string& path, PoseFileFormat format,
                                                    const std::vector<std::string>& names) {
  switch (format) {
    case PoseFileFormat::kPositions:
      return retrieval::readPositionsCsv(path);
    case PoseFileFormat::kManifest: {
      // The manifest's files are resolved against its folder; names are paths as the describer was given them.
      std::map<std::string, const std::string*> by_path;
      for (const auto& n : names) by_path.emplace(absoluteNormal(n), &n);
      std::vector<retrieval::PositionRecord> records;
      for (const auto& e : DatasetManifest::fromCsv(path).entries) {
        const auto it = by_path.find(absoluteNormal(e.file));
        if (it == by_path.end()) continue;
        retrieval::PositionRecord r;
        r.name = *it->second;
        r.position.x = e.x, r.position.y = e.y, r.position.z = e.z, r.position.has_z = e.has_z;
        if (e.has_orientation) {
          r.position.qx = e.qx, r.position.qy = e.qy, r.position.qz = e.qz, r.position.qw = e.qw;
          r.position.has_orientation = true;
        }
        try {
          r.position = retrieval::validatedPosition(r.position);
        } catch (const InvalidInputError& err) {
          throw FormatError(path + ": " + e.file + ": " + err.what());
        }
        r.run = e.run;
        r.time = e.time;
        records.push_back(std::move(r));
      }
      return records;
    }
    case PoseFileFormat::kKitti: {
      const auto poses = readKittiPoses(path);
      return matchByStem(path, names, [&](const std::string& name, std::size_t* row, Eigen::Isometry3d* pose) {
        const auto frame = frameNumberOf(name);
        if (!frame || *frame >= poses.size()) return false;
        *row = *frame;
        *pose = poses[*row];
        return true;
      });
    }
    case PoseFileFormat::kTum: {
      const auto poses = readTumPoses(path);
      std::vector<std::pair<double, std::size_t>> by_time;
      for (std::size_t i = 0; i < poses.size(); ++i) by_time.emplace_back(poses[i].time, i);
      std::sort(by_time.begin(), by_time.end());
      return matchByStem(path, names, [&](const std::string& name, std::size_t* row, Eigen::Isometry3d* pose) {
        const auto time = timeOf(name);
        if (!time) return false;
        const double t = *time;
        // The nearest time within 1 ms: times in file names are printed with fewer digits than the trajectory's.
        auto it = std::lower_bound(by_time.begin(), by_time.end(), std::make_pair(t - 1e-3, std::size_t{0}));
        if (it == by_time.end() || std::abs(it->first - t) > 1e-3) return false;
        for (auto next = it + 1; next != by_time.end() && std::abs(next->first - t) < std::abs(it->first - t); ++next)
          it = next;
        *row = it->second;
        *pose = poses[*row].pose;
        return true;
      });
    }
  }
  return {};
}

}  // namespace datasets
}  // namespace pcl_hfl
