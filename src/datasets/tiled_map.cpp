#include <pcl_hfl/datasets/tiled_map.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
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

TiledMap retileMap(const std::vector<std::string>& pcd_files, const std::string& dir, double tile_size,
                   std::size_t max_buffered_points) {
  if (!(tile_size > 0.0)) throw InvalidInputError("the tile size must be positive");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw IOError("cannot create '" + dir + "': " + ec.message());
  for (const auto& entry : fs::directory_iterator(dir, ec))  // a killed earlier run's spill files would add twice
    if (entry.path().filename().string().rfind(".spill_", 0) == 0) fs::remove(entry.path(), ec);
  // One flat buffer, allocated once (per-tile vectors that grow and shrink fragment the heap): points wait in it
  // with their tile until it is full, then go to the tiles' spill files grouped by tile, in input order.
  using Key = std::pair<long long, long long>;
  std::map<Key, std::uint32_t> tile_of;
  std::vector<Key> keys;
  std::vector<std::size_t> spilled;  // points per tile's spill file
  max_buffered_points = std::max<std::size_t>(max_buffered_points, 1);
  std::vector<float> xyz, grouped;
  std::vector<std::uint32_t> tiles;
  xyz.reserve(3 * max_buffered_points);
  tiles.reserve(max_buffered_points);
  bool have_origin = false;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  const auto spillName = [&](std::uint32_t t) {
    return (fs::path(dir) / (".spill_" + std::to_string(keys[t].first) + "_" + std::to_string(keys[t].second) + ".xyz"))
        .string();
  };
  const auto spill = [&] {
    std::vector<std::size_t> start(keys.size() + 1, 0);
    for (std::uint32_t t : tiles) ++start[t + 1];
    for (std::size_t t = 1; t < start.size(); ++t) start[t] += start[t - 1];
    grouped.resize(xyz.size());
    std::vector<std::size_t> next(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < tiles.size(); ++i) std::copy_n(&xyz[3 * i], 3, &grouped[3 * next[tiles[i]]++]);
    for (std::uint32_t t = 0; t < keys.size(); ++t) {
      const std::size_t count = start[t + 1] - start[t];
      if (count == 0) continue;
      std::ofstream out(spillName(t), std::ios::binary | std::ios::app);
      out.write(reinterpret_cast<const char*>(&grouped[3 * start[t]]), static_cast<std::streamsize>(3 * count * sizeof(float)));
      if (!out) throw IOError("cannot write the spill file '" + spillName(t) + "'");
      spilled[t] += count;
    }
    xyz.clear();
    tiles.clear();
  };
  for (const auto& file : pcd_files)
    io::streamPointsPCD(file, std::size_t(1) << 20, [&](const std::vector<Eigen::Vector3d>& chunk) {
      if (!have_origin && !chunk.empty()) {
        // Float32 keeps ~7 digits: coordinates beyond 1e4 m are stored relative to a rounded first point.
        for (int a = 0; a < 3; ++a)
          origin[a] = std::abs(chunk[0][a]) > 1e4 ? std::round(chunk[0][a] / 1000.0) * 1000.0 : 0.0;
        have_origin = true;
      }
      for (const auto& p : chunk) {
        const Eigen::Vector3d q = p - origin;
        const Key k{static_cast<long long>(std::floor(q.x() / tile_size)), static_cast<long long>(std::floor(q.y() / tile_size))};
        const auto it = tile_of.emplace(k, static_cast<std::uint32_t>(keys.size())).first;
        if (it->second == keys.size()) {
          keys.push_back(k);
          spilled.push_back(0);
        }
        xyz.insert(xyz.end(), {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())});
        tiles.push_back(it->second);
        if (tiles.size() == max_buffered_points) spill();
      }
    });
  spill();
  std::vector<float>().swap(xyz);
  std::vector<float>().swap(grouped);
  if (keys.empty()) throw InvalidInputError("the map holds no finite point");
  TiledMap map;
  for (const auto& entry : tile_of) {  // in tile order
    const std::uint32_t t = entry.second;
    PointMatrix points(static_cast<Eigen::Index>(spilled[t]), 3);
    std::ifstream in(spillName(t), std::ios::binary);
    in.read(reinterpret_cast<char*>(points.data()), static_cast<std::streamsize>(points.size() * sizeof(float)));
    if (!in) throw IOError("cannot read back the spill file '" + spillName(t) + "'");
    in.close();
    const Key& k = entry.first;
    const std::string name = "tile_" + std::to_string(k.first) + "_" + std::to_string(k.second) + ".pcd";
    io::writePointsPCD((fs::path(dir) / name).string(), points);
    std::remove(spillName(t).c_str());
    MapTile tile;
    tile.file = (fs::path(dir) / name).string();
    tile.xmin = origin.x() + tile_size * static_cast<double>(k.first);
    tile.ymin = origin.y() + tile_size * static_cast<double>(k.second);
    tile.xmax = tile.xmin + tile_size;
    tile.ymax = tile.ymin + tile_size;
    tile.origin = origin;
    map.tiles.push_back(std::move(tile));
  }
  TiledMap listed = map;  // tiles.csv names the files relative to itself
  for (auto& t : listed.tiles) t.file = fs::path(t.file).filename().string();
  listed.writeTilesCsv((fs::path(dir) / "tiles.csv").string());
  return map;
}

}  // namespace datasets
}  // namespace pcl_hfl
