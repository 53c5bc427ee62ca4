#include <pcl_hfl/simulation/tiled_map_writer.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/simulation/pcd_output.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr std::size_t kRecordBytes = 17;  // 4 floats + the label, packed on disk

std::string tileName(const std::pair<int, int>& t) {
  return "tile_" + std::to_string(t.first) + "_" + std::to_string(t.second);
}
}  // namespace

TiledMapWriter::TiledMapWriter(const std::string& aerial_dir, const std::string& labels_dir,
                               const Eigen::AlignedBox2d& bounds, double tile_size, std::size_t buffer_points)
    : dir_(aerial_dir), labels_dir_(labels_dir), bounds_(bounds), tile_(tile_size), buffer_limit_(buffer_points) {
  if (!(tile_size > 0) || bounds.isEmpty()) throw InvalidInputError("TiledMapWriter: need a positive tile size and bounds");
  nx_ = std::max(1, static_cast<int>(std::ceil(bounds.sizes().x() / tile_ - 1e-9)));
  ny_ = std::max(1, static_cast<int>(std::ceil(bounds.sizes().y() / tile_ - 1e-9)));
  for (const std::string& d : {dir_, labels_dir_}) {
    if (d.empty()) continue;
    std::error_code ec;
    std::filesystem::create_directories(d, ec);
    if (ec) throw IOError("cannot create '" + d + "': " + ec.message());
  }
}

TiledMapWriter::~TiledMapWriter() {
  for (const auto& s : spilled_) std::remove(spillPath(s.first).c_str());
}

std::string TiledMapWriter::spillPath(const std::pair<int, int>& tile) const { return dir_ + "/." + tileName(tile) + ".spill"; }

void TiledMapWriter::add(const std::vector<ScanPoint>& points) {
  for (const auto& p : points) {
    const int i = std::clamp(static_cast<int>(std::floor((p.position.x() - bounds_.min().x()) / tile_)), 0, nx_ - 1);
    const int j = std::clamp(static_cast<int>(std::floor((p.position.y() - bounds_.min().y()) / tile_)), 0, ny_ - 1);
    buffers_[{i, j}].push_back({p.position.x(), p.position.y(), p.position.z(), p.intensity,
                                static_cast<std::uint8_t>(p.label)});
  }
  buffered_ += points.size();
  points_ += points.size();
  if (buffered_ >= buffer_limit_) spill();
}

void TiledMapWriter::spill() {
  for (auto& [tile, records] : buffers_) {
    if (records.empty()) continue;
    const std::string path = spillPath(tile);
    std::ofstream out(path, std::ios::binary | std::ios::app);
    for (const auto& r : records) out.write(reinterpret_cast<const char*>(&r), kRecordBytes);
    if (!out) throw IOError("cannot write the spill file '" + path + "'");
    spilled_[tile] += records.size();
    records.clear();
    records.shrink_to_fit();
  }
  buffered_ = 0;
}

void TiledMapWriter::finish() {
  std::map<std::pair<int, int>, bool> tiles;
  for (const auto& b : buffers_)
    if (!b.second.empty()) tiles[b.first] = true;
  for (const auto& s : spilled_) tiles[s.first] = true;
  std::ostringstream csv;
  csv << "file,xmin,ymin,xmax,ymax\n";
  for (const auto& entry : tiles) {
    const auto& tile = entry.first;
    std::vector<Record> records;
    const auto spilled = spilled_.find(tile);
    if (spilled != spilled_.end()) {
      std::ifstream in(spillPath(tile), std::ios::binary);
      records.resize(spilled->second);
      for (auto& r : records) in.read(reinterpret_cast<char*>(&r), kRecordBytes);
      if (!in) throw IOError("cannot read back the spill file '" + spillPath(tile) + "'");
    }
    auto& tail = buffers_[tile];
    records.insert(records.end(), tail.begin(), tail.end());
    std::vector<float> xyzi(records.size() * 4);
    std::vector<std::uint8_t> labels(records.size());
    for (std::size_t k = 0; k < records.size(); ++k) {
      xyzi[4 * k] = records[k].x;
      xyzi[4 * k + 1] = records[k].y;
      xyzi[4 * k + 2] = records[k].z;
      xyzi[4 * k + 3] = records[k].intensity;
      labels[k] = records[k].label;
    }
    const std::string name = tileName(tile);
    writeBinaryPcd(dir_ + "/" + name + ".pcd", {{"x"}, {"y"}, {"z"}, {"intensity"}}, xyzi.data(), records.size());
    if (!labels_dir_.empty()) writeLabels(labels_dir_ + "/" + name + ".labels", labels);
    const double x0 = bounds_.min().x() + tile.first * tile_, y0 = bounds_.min().y() + tile.second * tile_;
    char line[160];
    std::snprintf(line, sizeof(line), "%s.pcd,%.3f,%.3f,%.3f,%.3f\n", name.c_str(), x0, y0,
                  std::min(x0 + tile_, bounds_.max().x()), std::min(y0 + tile_, bounds_.max().y()));
    csv << line;
    ++tiles_written_;
    tail.clear();
    tail.shrink_to_fit();
  }
  io::writeFileAtomically(dir_ + "/tiles.csv", csv.str());
  for (const auto& s : spilled_) std::remove(spillPath(s.first).c_str());
  spilled_.clear();
}

}  // namespace simulation
}  // namespace pcl_hfl
