// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/tiled_map.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>

namespace pcl_hfl {
namespace datasets {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  for (std::string f; std::getline(ss, f, ',');) {
    const auto b = f.find_first_not_of(" \t\r");
    out.push_back(b == std::string::npos ? "" : f.substr(b, f.find_last_not_of(" \t\r") - b + 1));
  }
  return out;
}

}  // namespace

TiledMap TiledMap::readTilesCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read tile list '" + path + "'");
  const fs::path base = fs::path(path).parent_path();
  TiledMap map;
  std::string line;
  bool header = true;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const auto f = splitCsv(line);
    if (f.empty() || f[0].empty() || f[0][0] == '#') continue;
    const std::string where = path + ":" + std::to_string(lineno);
    if (header) {
      if (f[0] != "file") throw FormatError(where + ": expected the header file,xmin,ymin,xmax,ymax[,ox,oy,oz]");
      header = false;
      continue;
    }
    if (f.size() != 5 && f.size() != 8) throw FormatError(where + ": expected 5 or 8 fields");
    double v[7] = {0, 0, 0, 0, 0, 0, 0};
    for (std::size_t i = 1; i < f.size(); ++i) {
      char* end = nullptr;
      v[i - 1] = std::strtod(f[i].c_str(), &end);
      if (f[i].empty() || *end != '\0' || !std::isfinite(v[i - 1])) throw FormatError(where + ": '" + f[i] + "' is not a number");
    }
    MapTile t;
    t.file = fs::path(f[0]).is_absolute() ? f[0] : (base / f[0]).string();
    t.xmin = v[0];
    t.ymin = v[1];
    t.xmax = v[2];
    t.ymax = v[3];
    t.origin = Eigen::Vector3d(v[4], v[5], v[6]);
    if (!(t.xmin <= t.xmax && t.ymin <= t.ymax)) throw FormatError(where + ": empty extent");
    map.tiles.push_back(std::move(t));
  }
  if (map.tiles.empty()) throw FormatError("tile list '" + path + "' lists no tile");
  return map;
}

void TiledMap::writeTilesCsv(const std::string& path) const {
  std::ostringstream out;
  out.precision(12);
  out << "file,xmin,ymin,xmax,ymax,ox,oy,oz\n";
  for (const auto& t : tiles)
    out << t.file << "," << t.xmin << "," << t.ymin << "," << t.xmax << "," << t.ymax << "," << t.origin.x() << ","
        << t.origin.y() << "," << t.origin.z() << "\n";
  io::writeFileAtomically(path, out.str());
}

Eigen::Vector4d TiledMap::bounds() const {
  Eigen::Vector4d b(INFINITY, INFINITY, -INFINITY, -INFINITY);
  for (const auto& t : tiles) {
    b[0] = std::min(b[0], t.xmin);
    b[1] = std::min(b[1], t.ymin);
    b[2] = std::max(b[2], t.xmax);
    b[3] = std::max(b[3], t.ymax);
  }
  return b;
}

TiledMapWriter::TiledMapWriter(const std::string& dir, const Options& options)
    : dir_(dir),
      options_(options),
      record_bytes_(3 * sizeof(float) + (options.intensity ? sizeof(float) : 0) + (options.labels ? 1 : 0)),
      have_origin_(false) {
  if (!(options_.tile_size > 0.0)) throw InvalidInputError("the tile size must be positive");
  if (options_.has_origin) setOrigin(options_.origin);
  options_.max_buffered_points = std::max<std::size_t>(options_.max_buffered_points, 1);
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw IOError("cannot create '" + dir_ + "': " + ec.message());
  for (const auto& entry : fs::directory_iterator(dir_, ec))  // a killed earlier run's spill files would add twice
    if (entry.path().filename().string().rfind(".spill_", 0) == 0) fs::remove(entry.path(), ec);
  records_.reserve(record_bytes_ * options_.max_buffered_points);
  tiles_.reserve(options_.max_buffered_points);
}

TiledMapWriter::~TiledMapWriter() {
  for (std::uint32_t t = 0; t < keys_.size(); ++t)
    if (spilled_[t]) std::remove(spillPath(t).c_str());
}

std::string TiledMapWriter::spillPath(std::uint32_t t) const {
  return (fs::path(dir_) / (".spill_" + std::to_string(keys_[t].first) + "_" + std::to_string(keys_[t].second) + ".bin"))
      .string();
}

void TiledMapWriter::setOrigin(const Eigen::Vector3d& origin) {
  origin_ = origin;
  have_origin_ = true;
  if (options_.area.isEmpty()) return;
  const double t = options_.tile_size;
  const Eigen::Vector2d lo = options_.area.min() - origin_.head<2>(), hi = options_.area.max() - origin_.head<2>();
  min_key_ = {static_cast<long long>(std::floor(lo.x() / t)), static_cast<long long>(std::floor(lo.y() / t))};
  max_key_ = {std::max(min_key_.first, static_cast<long long>(std::ceil(hi.x() / t - 1e-9)) - 1),
              std::max(min_key_.second, static_cast<long long>(std::ceil(hi.y() / t - 1e-9)) - 1)};
}

std::uint32_t TiledMapWriter::tileOf(const Eigen::Vector3d& q) {
  const double t = options_.tile_size;
  Key k{static_cast<long long>(std::floor(q.x() / t)), static_cast<long long>(std::floor(q.y() / t))};
  if (!options_.area.isEmpty()) {
    k.first = std::clamp(k.first, min_key_.first, max_key_.first);
    k.second = std::clamp(k.second, min_key_.second, max_key_.second);
  }
  const auto it = tile_of_.emplace(k, static_cast<std::uint32_t>(keys_.size())).first;
  if (it->second == keys_.size()) {
    keys_.push_back(k);
    spilled_.push_back(0);
  }
  return it->second;
}

void TiledMapWriter::add(const Eigen::Vector3d& point, float intensity, std::uint8_t label) {
  if (!have_origin_) {
    // Float32 keeps ~7 digits: coordinates beyond 1e4 m are stored relative to a rounded first point.
    Eigen::Vector3d origin;
    for (int a = 0; a < 3; ++a) origin[a] = std::abs(point[a]) > 1e4 ? std::round(point[a] / 1000.0) * 1000.0 : 0.0;
    setOrigin(origin);
  }
  const Eigen::Vector3d q = point - origin_;
  tiles_.push_back(tileOf(q));
  const float xyz[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())};
  const char* bytes = reinterpret_cast<const char*>(xyz);
  records_.insert(records_.end(), bytes, bytes + sizeof xyz);
  if (options_.intensity) {
    bytes = reinterpret_cast<const char*>(&intensity);
    records_.insert(records_.end(), bytes, bytes + sizeof intensity);
  }
  if (options_.labels) records_.push_back(static_cast<char>(label));
  ++points_;
  if (tiles_.size() == options_.max_buffered_points) spill();
}

void TiledMapWriter::group() {
  start_.assign(keys_.size() + 1, 0);
  for (std::uint32_t t : tiles_) ++start_[t + 1];
  for (std::size_t t = 1; t < start_.size(); ++t) start_[t] += start_[t - 1];
  grouped_.resize(records_.size());
  std::vector<std::size_t> next(start_.begin(), start_.end() - 1);
  for (std::size_t i = 0; i < tiles_.size(); ++i)
    std::copy_n(&records_[record_bytes_ * i], record_bytes_, &grouped_[record_bytes_ * next[tiles_[i]]++]);
  records_.clear();
  tiles_.clear();
}

void TiledMapWriter::spill() {
  group();
  for (std::uint32_t t = 0; t < keys_.size(); ++t) {
    const std::size_t count = start_[t + 1] - start_[t];
    if (count == 0) continue;
    std::ofstream out(spillPath(t), std::ios::binary | std::ios::app);
    out.write(&grouped_[record_bytes_ * start_[t]], static_cast<std::streamsize>(record_bytes_ * count));
    if (!out) throw IOError("cannot write the spill file '" + spillPath(t) + "'");
    spilled_[t] += count;
  }
}

TiledMap TiledMapWriter::finish(const TileLabels& labels) {
  group();
  std::vector<char>().swap(records_);
  std::vector<std::uint32_t>().swap(tiles_);
  std::vector<float> intensity;
  std::vector<std::uint8_t> label;
  std::vector<char> records;
  TiledMap map;
  for (const auto& entry : tile_of_) {  // in tile order
    const std::uint32_t t = entry.second;
    const std::size_t buffered = start_[t + 1] - start_[t], n = spilled_[t] + buffered;
    records.resize(record_bytes_ * n);
    if (spilled_[t]) {
      std::ifstream in(spillPath(t), std::ios::binary);
      in.read(records.data(), static_cast<std::streamsize>(record_bytes_ * spilled_[t]));
      if (!in) throw IOError("cannot read back the spill file '" + spillPath(t) + "'");
    }
    std::copy_n(&grouped_[record_bytes_ * start_[t]], record_bytes_ * buffered, &records[record_bytes_ * spilled_[t]]);
    PointMatrix points(static_cast<Eigen::Index>(n), 3);
    intensity.resize(options_.intensity ? n : 0);
    label.resize(options_.labels ? n : 0);
    for (std::size_t i = 0; i < n; ++i) {
      const char* r = &records[record_bytes_ * i];
      std::memcpy(points.row(static_cast<Eigen::Index>(i)).data(), r, 3 * sizeof(float));
      if (options_.intensity) std::memcpy(&intensity[i], r + 3 * sizeof(float), sizeof(float));
      if (options_.labels) label[i] = static_cast<std::uint8_t>(r[record_bytes_ - 1]);
    }
    const Key& k = entry.first;
    const std::string name = "tile_" + std::to_string(k.first) + "_" + std::to_string(k.second) + ".pcd";
    io::PcdPointFields fields;
    if (options_.intensity) fields.intensity = &intensity;
    io::writePointsPCD((fs::path(dir_) / name).string(), points, fields);
    if (spilled_[t]) std::remove(spillPath(t).c_str());
    spilled_[t] = 0;
    MapTile tile;
    tile.file = (fs::path(dir_) / name).string();
    tile.xmin = origin_.x() + options_.tile_size * static_cast<double>(k.first);
    tile.ymin = origin_.y() + options_.tile_size * static_cast<double>(k.second);
    tile.xmax = tile.xmin + options_.tile_size;
    tile.ymax = tile.ymin + options_.tile_size;
    if (!options_.area.isEmpty()) {
      tile.xmin = std::max(tile.xmin, options_.area.min().x());
      tile.ymin = std::max(tile.ymin, options_.area.min().y());
      tile.xmax = std::min(tile.xmax, options_.area.max().x());
      tile.ymax = std::min(tile.ymax, options_.area.max().y());
    }
    tile.origin = origin_;
    if (labels) labels(tile, label);
    map.tiles.push_back(std::move(tile));
  }
  std::vector<char>().swap(grouped_);
  TiledMap listed = map;  // tiles.csv names the files relative to itself
  for (auto& t : listed.tiles) t.file = fs::path(t.file).filename().string();
  listed.writeTilesCsv((fs::path(dir_) / "tiles.csv").string());
  return map;
}

TiledMap retileMap(const std::vector<std::string>& pcd_files, const std::string& dir, double tile_size,
                   std::size_t max_buffered_points) {
  TiledMapWriter::Options options;
  options.tile_size = tile_size;
  options.max_buffered_points = max_buffered_points;
  TiledMapWriter writer(dir, options);
  for (const auto& file : pcd_files)
    io::streamPointsPCD(file, std::size_t(1) << 20, [&](const std::vector<Eigen::Vector3d>& chunk) {
      for (const auto& p : chunk) writer.add(p);
    });
  if (writer.getPoints() == 0) throw InvalidInputError("the map holds no finite point");
  return writer.finish();
}

}  // namespace datasets
}  // namespace pcl_hfl
