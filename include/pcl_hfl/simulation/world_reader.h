// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file world_reader.h Reads back what WorldSimulation wrote: the runs (poses, times, scans), the aerial tiles and
 *  the true terrain. Runs and tiles are datasets layouts, read by their readers (datasets::readSequence,
 *  datasets::TiledMap::readTilesCsv); the realism check, the pictures and the tests go through it. */
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/terrain.h>

namespace pcl_hfl {
namespace simulation {

class WorldReader {
 public:
  using Points = std::vector<Eigen::Vector3f>;
  struct Run {
    std::string name;
    std::vector<Eigen::Isometry3d> poses;  ///< map_T_sensor per scan
    std::vector<double> times;             ///< seconds per scan
  };
  struct Tile {
    std::string file;            ///< relative to aerial/
    Eigen::AlignedBox2d bounds;  ///< the tile's extent in the map frame
    Eigen::Vector3f origin = Eigen::Vector3f::Zero();  ///< the tile's points are map coordinates minus this
  };

  /** Reads the run indices, aerial/tiles.csv and truth/terrain.pcd of \p world_dir (scans and tiles are read on
   *  demand). \throws IOError / FormatError. */
  explicit WorldReader(const std::string& world_dir);

  const std::string& getDirectory() const { return dir_; }
  const std::vector<Run>& getRuns() const { return runs_; }
  const std::vector<Tile>& getTiles() const { return tiles_; }
  const Terrain& getTerrain() const { return terrain_; }

  /** x y z of scan \p index of run \p run, in its file's frame. */
  Points loadScan(std::size_t run, std::size_t index) const;
  /** Scans of \p run within +-window/2 of \p time, moved to the map frame with their poses and cropped to a
   *  horizontal disc of \p radius round the pose nearest \p time; \p centre receives that pose's position. */
  Points aggregate(std::size_t run, double time, double window, double radius, Eigen::Vector2d* centre = nullptr) const;
  /** Aerial points (map frame) within a horizontal disc (tiles cached, a few at a time). */
  Points aerialDisc(const Eigen::Vector2d& centre, double radius) const;
  /** Points in all aerial tiles (from the headers). */
  std::size_t aerialPoints() const;

  static Points loadPoints(const std::string& pcd_path);
  static Points cropDisc(const Points& points, const Eigen::Vector2d& centre, double radius);

 private:
  std::string dir_;
  std::vector<Run> runs_;
  std::vector<Tile> tiles_;
  Terrain terrain_;
  mutable std::map<std::string, Points> tile_cache_;
};

}  // namespace simulation
}  // namespace pcl_hfl
