// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/world_reader.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

namespace {
namespace fs = std::filesystem;
constexpr std::size_t kTileCache = 6;

Terrain loadTerrain(const std::string& path) {
  pcl::PointCloud<pcl::PointXYZ> grid;
  if (pcl::PCDReader().read(path, grid) < 0) throw IOError("cannot read '" + path + "'");
  if (grid.width < 2 || grid.height < 2) throw FormatError("'" + path + "' is not an organised heightfield");
  const double spacing = grid.at(1, 0).x - grid.at(0, 0).x;
  if (!(spacing > 0)) throw FormatError("'" + path + "': heightfield nodes are not spaced along x");
  Terrain t((grid.width - 1) * spacing, (grid.height - 1) * spacing, spacing);
  for (std::uint32_t j = 0; j < grid.height; ++j)
    for (std::uint32_t i = 0; i < grid.width; ++i)
      t.setNodeHeight(static_cast<int>(i), static_cast<int>(j), grid.at(i, j).z);
  return t;
}
}  // namespace

WorldReader::WorldReader(const std::string& world_dir) : dir_(world_dir) {
  terrain_ = loadTerrain(dir_ + "/truth/terrain.pcd");
  std::vector<std::string> names;
  if (fs::is_directory(dir_ + "/runs"))
    for (const auto& e : fs::directory_iterator(dir_ + "/runs"))
      if (e.is_directory()) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  for (const auto& name : names) {
    // The run layout is the datasets' `sequence` layout: read by its one reader.
    const datasets::Sequence sequence = datasets::readSequence(dir_ + "/runs/" + name, datasets::SequenceLayout::kSequence);
    Run run;
    run.name = name;
    for (const auto& f : sequence.frames) {
      if (!std::isfinite(f.time)) throw FormatError("'" + dir_ + "/runs/" + name + "': no times.txt");
      run.poses.push_back(f.pose);
      run.times.push_back(f.time);
    }
    runs_.push_back(std::move(run));
  }
  const std::string tile_list = dir_ + "/aerial/tiles.csv";
  if (fs::exists(tile_list))
    for (const auto& t : datasets::TiledMap::readTilesCsv(tile_list).tiles)
      tiles_.push_back({fs::path(t.file).lexically_relative(dir_ + "/aerial").string(),
                        Eigen::AlignedBox2d(Eigen::Vector2d(t.xmin, t.ymin), Eigen::Vector2d(t.xmax, t.ymax)),
                        t.origin.cast<float>()});
}

WorldReader::Points WorldReader::loadPoints(const std::string& pcd_path) {
  pcl::PointCloud<pcl::PointXYZ> cloud;
  if (pcl::PCDReader().read(pcd_path, cloud) < 0) throw IOError("cannot read '" + pcd_path + "'");
  Points out;
  out.reserve(cloud.size());
  for (const auto& p : cloud) out.emplace_back(p.x, p.y, p.z);
  return out;
}

WorldReader::Points WorldReader::cropDisc(const Points& points, const Eigen::Vector2d& centre, double radius) {
  Points out;
  for (const auto& p : points)
    if ((p.head<2>().cast<double>() - centre).squaredNorm() <= radius * radius) out.push_back(p);
  return out;
}

WorldReader::Points WorldReader::loadScan(std::size_t run, std::size_t index) const {
  char name[32];
  std::snprintf(name, sizeof(name), "/scans/%06zu.pcd", index);
  return loadPoints(dir_ + "/runs/" + runs_.at(run).name + name);
}

WorldReader::Points WorldReader::aggregate(std::size_t run, double time, double window, double radius,
                                           Eigen::Vector2d* centre) const {
  const Run& r = runs_.at(run);
  if (r.times.empty()) return {};
  const auto nearest = static_cast<std::size_t>(
      std::min_element(r.times.begin(), r.times.end(),
                       [&](double a, double b) { return std::abs(a - time) < std::abs(b - time); }) -
      r.times.begin());
  const Eigen::Vector2d c = r.poses[nearest].translation().head<2>();
  if (centre) *centre = c;
  Points out;
  for (std::size_t i = 0; i < r.times.size(); ++i) {
    if (std::abs(r.times[i] - time) > window / 2) continue;
    const Eigen::Isometry3f pose = r.poses[i].cast<float>();
    for (const auto& p : loadScan(run, i)) {
      const Eigen::Vector3f q = pose * p;
      if ((q.head<2>().cast<double>() - c).squaredNorm() <= radius * radius) out.push_back(q);
    }
  }
  return out;
}

WorldReader::Points WorldReader::aerialDisc(const Eigen::Vector2d& centre, double radius) const {
  Points out;
  const Eigen::AlignedBox2d query(Eigen::Vector2d(centre.array() - radius), Eigen::Vector2d(centre.array() + radius));
  for (const auto& t : tiles_) {
    // Edge tiles also hold the few points just outside the map.
    const Eigen::AlignedBox2d grown(Eigen::Vector2d(t.bounds.min().array() - 5.0),
                                    Eigen::Vector2d(t.bounds.max().array() + 5.0));
    if (!grown.intersects(query)) continue;
    auto it = tile_cache_.find(t.file);
    if (it == tile_cache_.end()) {
      if (tile_cache_.size() >= kTileCache) tile_cache_.clear();
      Points points = loadPoints(dir_ + "/aerial/" + t.file);
      for (auto& p : points) p += t.origin;
      it = tile_cache_.emplace(t.file, std::move(points)).first;
    }
    const Points c = cropDisc(it->second, centre, radius);
    out.insert(out.end(), c.begin(), c.end());
  }
  return out;
}

std::size_t WorldReader::aerialPoints() const {
  std::size_t n = 0;
  for (const auto& t : tiles_) {
    pcl::PCLPointCloud2 header;
    Eigen::Vector4f origin;
    Eigen::Quaternionf orientation;
    int version, type;
    unsigned int offset;
    const std::string path = dir_ + "/aerial/" + t.file;
    if (pcl::PCDReader().readHeader(path, header, origin, orientation, version, type, offset) < 0)
      throw IOError("cannot read '" + path + "'");
    n += static_cast<std::size_t>(header.width) * header.height;
  }
  return n;
}

}  // namespace simulation
}  // namespace pcl_hfl
