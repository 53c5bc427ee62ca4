#pragma once
/** \file tiled_map.h A large map-frame cloud as tiles with known bounds, read one tile at a time: what aerial submap
 *  generation streams over. The simulator writes this layout (`aerial/tile_<i>_<j>.pcd` + `aerial/tiles.csv`);
 *  retileMap makes it from any PCD map without holding the map in memory. */
#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace pcl_hfl {
namespace datasets {

struct MapTile {
  std::string file;                                    ///< PCD path (resolved against the tiles.csv folder)
  double xmin = 0.0, ymin = 0.0, xmax = 0.0, ymax = 0.0;  ///< the tile's extent in the map frame
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();    ///< the tile's points are map coordinates minus this
};

struct TiledMap {
  std::vector<MapTile> tiles;

  /** `file,xmin,ymin,xmax,ymax[,ox,oy,oz]` with a header line; files relative to the CSV's folder.
   *  \throws IOError, FormatError naming "file:line". */
  static TiledMap readTilesCsv(const std::string& path);
  /** Writes that CSV (files as stored, origin columns always), atomically. \throws IOError. */
  void writeTilesCsv(const std::string& path) const;
  /** min x, min y, max x, max y over the tiles. */
  Eigen::Vector4d bounds() const;
};

/** Splits the PCD files of a map into square tiles of \p tile_size metres under \p dir (`tile_<i>_<j>.pcd`, float32
 *  relative to a per-map origin chosen when coordinates exceed 1e4 m, so UTM maps keep their precision, plus
 *  `tiles.csv`). The files are streamed (io::streamPointsPCD); at most \p max_buffered_points points wait in memory
 *  (28 bytes each, allocated once), then go to per-tile spill files under \p dir; each tile is finally written from
 *  its spill file alone, so memory is bounded by the buffer and the largest tile, whatever the map's size.
 *  \throws IOError, FormatError, InvalidInputError (no point, bad tile size). */
TiledMap retileMap(const std::vector<std::string>& pcd_files, const std::string& dir, double tile_size = 100.0,
                   std::size_t max_buffered_points = std::size_t(1) << 23);

}  // namespace datasets
}  // namespace pcl_hfl
