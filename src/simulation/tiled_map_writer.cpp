// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/tiled_map_writer.h>

#include <filesystem>

#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/truth_writer.h>

namespace pcl_hfl {
namespace simulation {

TiledMapWriter::TiledMapWriter(const std::string& aerial_dir, const std::string& labels_dir,
                               const Eigen::AlignedBox2d& bounds, double tile_size, std::size_t buffer_points)
    : labels_dir_(labels_dir) {
  if (!(tile_size > 0) || bounds.isEmpty()) throw InvalidInputError("TiledMapWriter: need a positive tile size and bounds");
  datasets::TiledMapWriter::Options o;
  o.tile_size = tile_size;
  o.max_buffered_points = buffer_points;
  o.intensity = true;
  o.labels = !labels_dir.empty();
  o.has_origin = true;
  o.origin = Eigen::Vector3d(bounds.min().x(), bounds.min().y(), 0.0);
  o.area = bounds;
  tiles_ = std::make_unique<datasets::TiledMapWriter>(aerial_dir, o);
  if (!labels_dir_.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(labels_dir_, ec);
    if (ec) throw IOError("cannot create '" + labels_dir_ + "': " + ec.message());
  }
}

TiledMapWriter::~TiledMapWriter() = default;

std::size_t TiledMapWriter::getPoints() const { return tiles_->getPoints(); }

void TiledMapWriter::add(const std::vector<ScanPoint>& points) {
  for (const auto& p : points)
    tiles_->add(p.position.cast<double>(), p.intensity, static_cast<std::uint8_t>(p.label));
}

void TiledMapWriter::finish() {
  const auto labels = [&](const datasets::MapTile& tile, const std::vector<std::uint8_t>& codes) {
    if (!labels_dir_.empty())
      writeLabels(labels_dir_ + "/" + std::filesystem::path(tile.file).stem().string() + ".labels", codes);
  };
  tiles_written_ = tiles_->finish(labels).tiles.size();
}

}  // namespace simulation
}  // namespace pcl_hfl
