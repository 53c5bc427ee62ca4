// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file tiled_map_writer.h Writes the aerial map as one global cloud cut into square tiles through the datasets
 *  tiled-map writer (datasets::TiledMapWriter): aerial/tile_<i>_<j>.pcd (map frame, x y z intensity, i along x and j
 *  along y from the map's minimum corner) plus aerial/tiles.csv (`file,xmin,ymin,xmax,ymax,ox,oy,oz`, extents clipped
 *  to the map, origin the map's minimum corner) and, in truth/, one material code per point. Points arrive in
 *  flight order and are buffered, spilling to temporary files when the buffer is full, so a map of any size is
 *  written in bounded memory and in a deterministic order. */
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/simulation/lidar_simulator.h>

namespace pcl_hfl {
namespace datasets {
class TiledMapWriter;
}
namespace simulation {

class TiledMapWriter {
 public:
  /** \p bounds: the map area (tile (0, 0) starts at its minimum corner); \p labels_dir: where per-tile label files
   *  go (empty: none); \p buffer_points: points held in memory before spilling. \throws IOError,
   *  InvalidInputError for a non-positive tile size. */
  TiledMapWriter(const std::string& aerial_dir, const std::string& labels_dir, const Eigen::AlignedBox2d& bounds,
                 double tile_size, std::size_t buffer_points = std::size_t(1) << 22);
  ~TiledMapWriter();
  TiledMapWriter(const TiledMapWriter&) = delete;
  TiledMapWriter& operator=(const TiledMapWriter&) = delete;

  /** Adds map-frame points (outside the bounds they go to the nearest edge tile). \throws IOError on spilling. */
  void add(const std::vector<ScanPoint>& points);
  /** Writes every non-empty tile, its labels and tiles.csv; removes the spill files. \throws IOError. */
  void finish();

  std::size_t getPoints() const;
  std::size_t getTiles() const { return tiles_written_; }

 private:
  std::unique_ptr<datasets::TiledMapWriter> tiles_;
  std::string labels_dir_;
  std::size_t tiles_written_ = 0;
};

}  // namespace simulation
}  // namespace pcl_hfl
