// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/sequence.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include <Eigen/SVD>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/pcd_writer.h>

namespace pcl_hfl {
namespace datasets {
namespace {

namespace fs = std::filesystem;

// The defaults of each layout; LayoutOptions override them.
struct LayoutDefaults {
  const char* clouds_dir;
  const char* poses_file;
  const char* times_file;
  CloudEncoding encoding;
  bool kitti_poses;  ///< KITTI 3x4 text + times file, clouds named by index; else a CSV with time-named clouds
};

LayoutDefaults defaultsOf(SequenceLayout layout) {
  switch (layout) {
    case SequenceLayout::kSequence: return {"scans", "poses.txt", "times.txt", CloudEncoding::kPcd, true};
    case SequenceLayout::kKitti: return {"velodyne", "poses.txt", "times.txt", CloudEncoding::kFloat32XYZI, true};
    case SequenceLayout::kWildPlaces: return {"Clouds", "", "", CloudEncoding::kPcd, false};
    case SequenceLayout::kPointNetVlad:
      return {"pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv", "", CloudEncoding::kFloat64XYZ, false};
  }
  throw InvalidInputError("unknown layout");
}

const char* extensionOf(CloudEncoding e) { return e == CloudEncoding::kPcd ? ".pcd" : ".bin"; }

std::string join(const std::string& dir, const std::string& name) { return (fs::path(dir) / name).string(); }

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  return b == std::string::npos ? std::string() : s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  for (std::string f; std::getline(ss, f, ',');) out.push_back(trim(f));
  return out;
}

double number(const std::string& s, const std::string& where) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(v)) throw FormatError(where + ": '" + s + "' is not a finite number");
  return v;
}

std::vector<double> readOptionalTimes(const std::string& path, std::size_t expected) {
  if (!fs::exists(path)) return std::vector<double>(expected, std::numeric_limits<double>::quiet_NaN());  // no times
  const std::vector<double> read = readTimes(path);
  if (read.size() != expected)
    throw FormatError("'" + path + "' holds " + std::to_string(read.size()) + " times for " + std::to_string(expected) + " poses");
  return read;
}

// KITTI odometry calib.txt: the `Tr:` line maps velodyne to camera-0 coordinates.
bool readKittiCalibration(const std::string& path, Eigen::Isometry3d* tr) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (line.rfind("Tr:", 0) != 0) continue;
    std::istringstream ss(line.substr(3));
    *tr = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        if (!(ss >> tr->matrix()(r, c))) throw FormatError(path + ":" + std::to_string(lineno) + ": Tr needs 12 numbers");
    return true;
  }
  return false;
}

// A pose table with a header: timestamp (or time), x (or easting), y (or northing), [z], [qx, qy, qz, qw].
struct PoseRow {
  std::string time_text;
  double time;
  Eigen::Isometry3d pose;
};

std::vector<PoseRow> readPoseCsv(const std::string& path, bool* has_orientation) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read pose file '" + path + "'");
  std::string line;
  std::map<std::string, std::size_t> col;
  std::vector<PoseRow> rows;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    const auto f = splitCsv(trim(line));
    const std::string where = path + ":" + std::to_string(lineno);
    if (col.empty()) {
      for (std::size_t i = 0; i < f.size(); ++i) col[f[i]] = i;
      const auto alias = [&](const char* a, const char* b) {
        if (!col.count(a) && col.count(b)) col[a] = col[b];
      };
      alias("timestamp", "time");
      alias("x", "easting");
      alias("y", "northing");
      for (const char* need : {"timestamp", "x", "y"})
        if (!col.count(need)) throw FormatError(where + ": the header lacks '" + need + "' (timestamp,x,y[,z][,qx,qy,qz,qw])");
      *has_orientation = col.count("qx") && col.count("qy") && col.count("qz") && col.count("qw");
      continue;
    }
    const auto get = [&](const char* name) {
      const std::size_t i = col.at(name);
      if (i >= f.size()) throw FormatError(where + ": no field '" + std::string(name) + "'");
      return number(f[i], where);
    };
    PoseRow row;
    row.time_text = f[col.at("timestamp")];
    row.time = get("timestamp");
    row.pose = Eigen::Isometry3d::Identity();
    row.pose.translation() = Eigen::Vector3d(get("x"), get("y"), col.count("z") ? get("z") : 0.0);
    if (*has_orientation) {
      const Eigen::Quaterniond q(get("qw"), get("qx"), get("qy"), get("qz"));
      if (std::abs(q.norm() - 1.0) > 1e-3) throw FormatError(where + ": the quaternion is not a unit quaternion");
      row.pose.linear() = q.normalized().toRotationMatrix();
    }
    rows.push_back(std::move(row));
  }
  if (rows.empty()) throw FormatError("pose file '" + path + "' holds no pose");
  return rows;
}

Sequence readIndexed(const std::string& dir, const LayoutDefaults& d, const LayoutOptions& o, SequenceLayout layout) {
  const std::string clouds = join(dir, o.clouds_dir.empty() ? d.clouds_dir : o.clouds_dir);
  const std::string pose_path = join(dir, o.poses_file.empty() ? d.poses_file : o.poses_file);
  std::vector<Eigen::Isometry3d> poses;
  const bool without_poses = o.poses_optional && !fs::exists(pose_path);
  if (without_poses) {
    // The clouds alone, counted from 000000 on: a recording without a trajectory.
    char name[32];
    for (;; poses.push_back(Eigen::Isometry3d::Identity())) {
      std::snprintf(name, sizeof name, "%06zu", poses.size());
      if (!fs::exists(join(clouds, std::string(name) + extensionOf(d.encoding))) &&
          !(layout == SequenceLayout::kSequence && fs::exists(join(clouds, std::string(name) + ".bin"))))
        break;
    }
    if (poses.empty()) throw InvalidInputError("'" + clouds + "' holds no cloud 000000 (and '" + pose_path + "' is absent)");
  } else {
    poses = readKittiPoses(pose_path);
  }
  const auto times = readOptionalTimes(join(dir, o.times_file.empty() ? d.times_file : o.times_file), poses.size());
  Eigen::Isometry3d tr;
  if (layout == SequenceLayout::kKitti && readKittiCalibration(join(dir, o.calib_file.empty() ? "calib.txt" : o.calib_file), &tr))
    for (auto& p : poses) p = tr.inverse() * p * tr;  // camera-0 poses -> velodyne poses
  Sequence s;
  s.encoding = d.encoding;
  s.has_poses = !without_poses;
  char name[32];
  for (std::size_t i = 0; i < poses.size(); ++i) {
    std::snprintf(name, sizeof name, "%06zu", i);
    std::string file = join(clouds, std::string(name) + extensionOf(s.encoding));
    // MulRan-style keyframes may be float32 x y z i `.bin` files instead of PCDs.
    if (i == 0 && layout == SequenceLayout::kSequence && !fs::exists(file) && fs::exists(join(clouds, std::string(name) + ".bin"))) {
      s.encoding = CloudEncoding::kFloat32XYZI;
      file = join(clouds, std::string(name) + ".bin");
    }
    if (!fs::exists(file))
      throw InvalidInputError(pose_path + ": pose " + std::to_string(i + 1) + " has no cloud '" + file + "'");
    s.frames.push_back({file, poses[i], times[i]});
  }
  return s;
}

std::string firstExisting(const std::string& dir, const std::vector<std::string>& names) {
  for (const auto& n : names)
    if (fs::exists(join(dir, n))) return join(dir, n);
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  throw IOError("'" + dir + "' holds none of " + list);
}

Sequence readTimeNamed(const std::string& dir, const LayoutDefaults& d, const LayoutOptions& o, SequenceLayout layout) {
  const std::string clouds = join(dir, o.clouds_dir.empty() ? d.clouds_dir : o.clouds_dir);
  const std::string pose_path = !o.poses_file.empty() ? join(dir, o.poses_file)
                                : layout == SequenceLayout::kWildPlaces
                                    ? firstExisting(dir, {"poses_fixed.csv", "poses_aligned.csv", "poses.csv"})
                                    : join(dir, d.poses_file);
  Sequence s;
  s.encoding = d.encoding;
  const auto rows = readPoseCsv(pose_path, &s.has_orientation);
  if (layout == SequenceLayout::kPointNetVlad) {
    // Oxford / in-house: `<timestamp>.bin` named exactly as the CSV writes the timestamp (microseconds).
    for (const auto& r : rows) {
      const std::string file = join(clouds, r.time_text + ".bin");
      if (!fs::exists(file)) throw InvalidInputError(pose_path + ": no cloud '" + file + "'");
      s.frames.push_back({file, r.pose, r.time * 1e-6});
    }
    return s;
  }
  // Wild-Places: `<seconds>.pcd`; matched to the pose rows by time.
  std::vector<std::pair<double, std::string>> files;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(clouds, ec)) {
    if (entry.path().extension() != ".pcd") continue;
    char* end = nullptr;
    const std::string stem = entry.path().stem().string();
    const double t = std::strtod(stem.c_str(), &end);
    if (!stem.empty() && *end == '\0') files.emplace_back(t, entry.path().string());
  }
  if (ec) throw IOError("cannot list '" + clouds + "': " + ec.message());
  std::sort(files.begin(), files.end());
  for (const auto& r : rows) {
    const auto it = std::lower_bound(files.begin(), files.end(), std::make_pair(r.time - 1e-3, std::string()));
    if (it == files.end() || std::abs(it->first - r.time) > 1e-3)
      throw InvalidInputError(pose_path + ": no cloud in '" + clouds + "' for the pose at time " + r.time_text);
    s.frames.push_back({it->second, r.pose, r.time});
  }
  return s;
}

}  // namespace

std::vector<double> readTimes(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read times file '" + path + "'");
  std::vector<double> read;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno)
    if (!trim(line).empty()) read.push_back(number(trim(line), path + ":" + std::to_string(lineno)));
  return read;
}

std::vector<Eigen::Isometry3d> readKittiPoses(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read pose file '" + path + "'");
  std::vector<Eigen::Isometry3d> poses;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (trim(line).empty()) continue;
    std::istringstream ss(line);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        if (!(ss >> pose.matrix()(r, c)) || !std::isfinite(pose.matrix()(r, c)))
          throw FormatError(path + ":" + std::to_string(lineno) + ": expected 12 numbers (3x4 KITTI pose)");
    // Text poses carry ~6 digits, so their rotations are not quite orthonormal: take the nearest rotation (SVD),
    // so that the pose is an isometry and its quaternion reproduces it.
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(pose.linear(), Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d r = svd.matrixU() * svd.matrixV().transpose();
    if (r.determinant() < 0.0) throw FormatError(path + ":" + std::to_string(lineno) + ": the rotation is a reflection");
    pose.linear() = r;
    poses.push_back(pose);
  }
  if (poses.empty()) throw FormatError("pose file '" + path + "' holds no pose");
  return poses;
}

std::vector<TimedPose, Eigen::aligned_allocator<TimedPose>> readTumPoses(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read pose file '" + path + "'");
  std::vector<TimedPose, Eigen::aligned_allocator<TimedPose>> poses;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream ss(line);
    const std::string where = path + ":" + std::to_string(lineno);
    double v[8];
    for (double& x : v)
      if (!(ss >> x) || !std::isfinite(x)) throw FormatError(where + ": expected 8 numbers (TUM: time tx ty tz qx qy qz qw)");
    std::string extra;
    if (ss >> extra) throw FormatError(where + ": more than 8 fields (TUM: time tx ty tz qx qy qz qw)");
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1.0) > 1e-3) throw FormatError(where + ": the quaternion is not a unit quaternion");
    TimedPose p;
    p.time = v[0];
    p.pose.linear() = q.normalized().toRotationMatrix();
    p.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    poses.push_back(p);
  }
  if (poses.empty()) throw FormatError("pose file '" + path + "' holds no pose");
  return poses;
}

SequenceLayout parseSequenceLayout(const std::string& name) {
  if (name == "sequence" || name == "mulran") return SequenceLayout::kSequence;
  if (name == "kitti") return SequenceLayout::kKitti;
  if (name == "wild-places") return SequenceLayout::kWildPlaces;
  if (name == "pointnetvlad" || name == "oxford") return SequenceLayout::kPointNetVlad;
  throw InvalidInputError("unknown layout '" + name + "' (sequence, mulran, kitti, wild-places, pointnetvlad)");
}

std::string toString(SequenceLayout layout) {
  switch (layout) {
    case SequenceLayout::kSequence: return "sequence";
    case SequenceLayout::kKitti: return "kitti";
    case SequenceLayout::kWildPlaces: return "wild-places";
    case SequenceLayout::kPointNetVlad: return "pointnetvlad";
  }
  return "?";
}

io::LoadedCloud loadCloud(const std::string& path, CloudEncoding encoding) {
  if (encoding == CloudEncoding::kPcd) return io::loadPointsPCD(path);
  const std::string bytes = io::readFile(path);
  const bool doubles = encoding == CloudEncoding::kFloat64XYZ;
  const std::size_t record = doubles ? 3 * sizeof(double) : 4 * sizeof(float);
  if (bytes.size() % record)
    throw FormatError("'" + path + "' is not a whole number of " + std::to_string(record) + "-byte point records");
  const std::size_t n = bytes.size() / record;
  io::LoadedCloud out;
  out.num_in_file = n;
  out.points.resize(static_cast<Eigen::Index>(n), 3);
  Eigen::Index rows = 0;
  for (std::size_t i = 0; i < n; ++i) {
    float v[3];
    for (int a = 0; a < 3; ++a) {
      if (doubles) {
        double d;
        std::memcpy(&d, bytes.data() + i * record + a * sizeof(double), sizeof d);
        v[a] = static_cast<float>(d);
      } else {
        std::memcpy(&v[a], bytes.data() + i * record + a * sizeof(float), sizeof(float));
      }
    }
    if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]))) {
      ++out.num_non_finite;
      continue;
    }
    out.points.row(rows++) << v[0], v[1], v[2];
  }
  out.points.conservativeResize(rows, 3);
  return out;
}

void writeCloud(const std::string& path, const PointMatrix& points, CloudEncoding encoding,
                const io::PcdPointFields& fields) {
  if (encoding == CloudEncoding::kPcd) return io::writePointsPCD(path, points, fields);
  const bool doubles = encoding == CloudEncoding::kFloat64XYZ;
  if (fields.time || fields.label || (doubles && fields.intensity) || fields.width || fields.height)
    throw InvalidInputError("'" + path + "': " + (doubles ? "x y z" : "x y z intensity") +
                            " records hold no other field and no organised layout");
  const std::vector<float>* intensity = fields.intensity;
  if (intensity && intensity->size() != static_cast<std::size_t>(points.rows()))
    throw InvalidInputError("'" + path + "': " + std::to_string(intensity->size()) + " intensities for " +
                            std::to_string(points.rows()) + " points");
  std::string bytes;
  bytes.reserve(static_cast<std::size_t>(points.rows()) * (doubles ? 24 : 16));
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    if (doubles) {
      const double v[3] = {points(i, 0), points(i, 1), points(i, 2)};
      bytes.append(reinterpret_cast<const char*>(v), sizeof v);
    } else {
      const float v[4] = {points(i, 0), points(i, 1), points(i, 2),
                          intensity ? (*intensity)[static_cast<std::size_t>(i)] : 0.0f};
      bytes.append(reinterpret_cast<const char*>(v), sizeof v);
    }
  }
  io::writeFileAtomically(path, bytes);
}

ManifestEntry toManifestEntry(const SequenceFrame& f, const std::string& run, bool with_orientation) {
  ManifestEntry e;
  e.file = f.file;
  const Eigen::Vector3d t = f.pose.translation();
  e.x = t.x();
  e.y = t.y();
  e.z = t.z();
  e.has_z = with_orientation;  // position-only layouts have no height either
  e.run = run;
  e.time = f.time;
  if (with_orientation) {
    const Eigen::Quaterniond q(f.pose.linear());
    e.qx = q.x();
    e.qy = q.y();
    e.qz = q.z();
    e.qw = q.w();
    e.has_orientation = true;
  }
  return e;
}

DatasetManifest Sequence::toManifest() const {
  DatasetManifest m;
  for (const auto& f : frames) m.entries.push_back(toManifestEntry(f, name, has_orientation));
  return m;
}

Sequence readSequence(const std::string& dir, SequenceLayout layout, const LayoutOptions& options,
                      const std::string& name) {
  const LayoutDefaults d = defaultsOf(layout);
  Sequence s = d.kitti_poses ? readIndexed(dir, d, options, layout) : readTimeNamed(dir, d, options, layout);
  s.name = !name.empty() ? name : fs::path(dir).lexically_normal().filename().string();
  if (s.name.empty()) s.name = fs::path(dir).lexically_normal().parent_path().filename().string();
  return s;
}

std::vector<Sequence> readForest(const std::string& forest_dir, const LayoutOptions& options) {
  const std::string clouds = options.clouds_dir.empty() ? defaultsOf(SequenceLayout::kWildPlaces).clouds_dir : options.clouds_dir;
  std::vector<std::string> runs;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(forest_dir, ec))
    if (entry.is_directory() && fs::is_directory(entry.path() / clouds)) runs.push_back(entry.path().string());
  if (ec) throw IOError("cannot list '" + forest_dir + "': " + ec.message());
  if (runs.empty()) throw InvalidInputError("'" + forest_dir + "' holds no run with a '" + clouds + "' folder");
  std::sort(runs.begin(), runs.end());
  const std::string forest = fs::path(forest_dir).lexically_normal().filename().string();
  std::vector<Sequence> out;
  for (const auto& r : runs)
    out.push_back(readSequence(r, SequenceLayout::kWildPlaces, options, forest + "/" + fs::path(r).filename().string()));
  return out;
}

SequenceWriter::SequenceWriter(const std::string& dir, SequenceLayout layout, const LayoutOptions& options)
    : dir_(dir), layout_(layout) {
  const LayoutDefaults d = defaultsOf(layout);
  clouds_dir_ = join(dir, options.clouds_dir.empty() ? d.clouds_dir : options.clouds_dir);
  poses_file_ = join(dir, !options.poses_file.empty() ? options.poses_file : *d.poses_file ? d.poses_file : "poses.csv");
  times_file_ = d.kitti_poses ? join(dir, options.times_file.empty() ? d.times_file : options.times_file) : "";
  std::error_code ec;
  fs::create_directories(clouds_dir_, ec);
  if (ec) throw IOError("cannot create '" + clouds_dir_ + "': " + ec.message());
  if (layout == SequenceLayout::kWildPlaces) poses_ = "timestamp,x,y,z,qx,qy,qz,qw\n";
  if (layout == SequenceLayout::kPointNetVlad) poses_ = "timestamp,northing,easting\n";
}

std::string SequenceWriter::add(const PointMatrix& points, const Eigen::Isometry3d& pose, double time,
                                const io::PcdPointFields& fields) {
  const LayoutDefaults d = defaultsOf(layout_);
  std::ostringstream row, name;
  row << std::setprecision(17);
  if (d.kitti_poses) {
    name << std::setw(6) << std::setfill('0') << count_;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) row << (r || c ? " " : "") << pose.matrix()(r, c);
    std::ostringstream t;
    t << std::setprecision(17) << (std::isfinite(time) ? time : 0.0) << "\n";
    times_ += t.str();
  } else {
    if (!std::isfinite(time)) throw InvalidInputError(toString(layout_) + " names clouds by time: a frame has none");
    const Eigen::Vector3d t = pose.translation();
    if (layout_ == SequenceLayout::kWildPlaces) {
      char stamp[64];
      std::snprintf(stamp, sizeof stamp, "%.6f", time);
      name << stamp;
      const Eigen::Quaterniond q(pose.linear());
      row << stamp << "," << t.x() << "," << t.y() << "," << t.z() << "," << q.x() << "," << q.y() << "," << q.z()
          << "," << q.w();
    } else {
      name << std::llround(time * 1e6);
      row << name.str() << "," << t.y() << "," << t.x();
    }
  }
  const std::string path = join(clouds_dir_, name.str() + extensionOf(d.encoding));
  writeCloud(path, points, d.encoding, fields);
  poses_ += row.str() + "\n";
  ++count_;
  return path;
}

void SequenceWriter::finish() {
  io::writeFileAtomically(poses_file_, poses_);
  if (!times_file_.empty()) io::writeFileAtomically(times_file_, times_);
}

}  // namespace datasets
}  // namespace pcl_hfl
