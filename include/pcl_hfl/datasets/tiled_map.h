// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file tiled_map.h A large map-frame cloud as tiles with known bounds, read one tile at a time: what aerial submap
 *  generation streams over. TiledMapWriter writes this layout (`tile_<i>_<j>.pcd` + `tiles.csv`) in bounded
 *  memory: retileMap makes it from any PCD map, the simulator its aerial map (`aerial/`). */
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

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

/** Streams map-frame points into square tiles under a folder, in bounded memory: the one writer of the tiled-map
 *  layout. Tile (i, j) covers origin + [i·T, (i+1)·T) x [j·T, (j+1)·T) and is written as `tile_<i>_<j>.pcd` (binary
 *  float32 x y z, plus `intensity` when the options ask for it, relative to the origin), listed in `tiles.csv`
 *  (`file,xmin,ymin,xmax,ymax,ox,oy,oz`). Points wait in one buffer (allocated once); when it is full they go to
 *  per-tile spill files under the folder, grouped by tile, in input order. finish() writes the tiles in (i, j) order,
 *  each from its spill file and the rest of the buffer, so the bytes do not depend on the buffer size. */
class TiledMapWriter {
 public:
  struct Options {
    double tile_size = 100.0;
    std::size_t max_buffered_points = std::size_t(1) << 23;
    /** Tiles carry an `intensity` field. */
    bool intensity = false;
    /** Points carry a label (one byte), handed per tile to finish()'s callback (not written into the tiles). */
    bool labels = false;
    /** The origin; when unset, chosen from the first point: per axis 0, or the coordinate rounded to 1 km where it
     *  exceeds 1e4 m, so that float32 tiles of UTM-sized maps keep millimetres. */
    bool has_origin = false;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    /** When not empty, the map's extent: points outside it go to the nearest edge tile, and the tiles' extents in
     *  tiles.csv are clipped to it. */
    Eigen::AlignedBox2d area;
  };
  /** Receives each written tile (its file under the folder) and its points' labels, in file order. */
  using TileLabels = std::function<void(const MapTile& tile, const std::vector<std::uint8_t>& labels)>;

  /** Creates \p dir (removing spill files a killed earlier writer left). \throws IOError, InvalidInputError (a
   *  non-positive tile size). */
  TiledMapWriter(const std::string& dir, const Options& options);
  /** Removes the spill files. */
  ~TiledMapWriter();
  TiledMapWriter(const TiledMapWriter&) = delete;
  TiledMapWriter& operator=(const TiledMapWriter&) = delete;

  /** Adds one map-frame point. \throws IOError on spilling. */
  void add(const Eigen::Vector3d& point, float intensity = 0.0f, std::uint8_t label = 0);
  /** Writes every non-empty tile and tiles.csv, removes the spill files (once: the writer is done after it).
   *  \return the tiles, files under the folder. \throws IOError. */
  TiledMap finish(const TileLabels& labels = TileLabels());

  std::size_t getPoints() const { return points_; }

 private:
  using Key = std::pair<long long, long long>;
  void setOrigin(const Eigen::Vector3d& origin);
  std::uint32_t tileOf(const Eigen::Vector3d& q);
  void group();
  void spill();
  std::string spillPath(std::uint32_t tile) const;

  std::string dir_;
  Options options_;
  std::size_t record_bytes_;
  bool have_origin_;
  Eigen::Vector3d origin_;
  Key min_key_{0, 0}, max_key_{0, 0};     ///< the area's tiles (when it is set)
  std::map<Key, std::uint32_t> tile_of_;  ///< (i, j) -> tile number, in the order of first appearance
  std::vector<Key> keys_;
  std::vector<std::size_t> spilled_;      ///< records per tile's spill file
  std::vector<char> records_, grouped_;   ///< buffered records, and the same grouped by tile
  std::vector<std::uint32_t> tiles_;      ///< the tile of each buffered record
  std::vector<std::size_t> start_;        ///< after group(): where each tile's records start in grouped_
  std::size_t points_ = 0;
};

/** Splits the PCD files of a map into square tiles of \p tile_size metres under \p dir (`tile_<i>_<j>.pcd`, float32
 *  relative to a per-map origin chosen when coordinates exceed 1e4 m, so UTM maps keep their precision, plus
 *  `tiles.csv`) through a TiledMapWriter. The files are streamed (io::streamPointsPCD); at most
 *  \p max_buffered_points points wait in memory (28 bytes each, allocated once), then go to per-tile spill files under
 *  \p dir, so memory is bounded by the buffer and the largest tile, whatever the map's size.
 *  \throws IOError, FormatError, InvalidInputError (no point, bad tile size). */
TiledMap retileMap(const std::vector<std::string>& pcd_files, const std::string& dir, double tile_size = 100.0,
                   std::size_t max_buffered_points = std::size_t(1) << 23);

}  // namespace datasets
}  // namespace pcl_hfl
