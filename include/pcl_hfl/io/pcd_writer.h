// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pcd_writer.h Writing point clouds as binary PCD, atomically: x y z float32 and, when given, the per-point
 *  fields `intensity` (float32), `t` (float32) and `label` (uint8), in that order. The one writer of the clouds
 *  pcl_hfl makes (submaps, sequences, tiled maps, the simulator's scans, tiles and terrain, saved maps), readable by
 *  PCL and by loadPointsPCD. */
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace io {

/** The optional fields of a PCD beside x y z: each one given holds one value per point. */
struct PcdPointFields {
  const std::vector<float>* intensity = nullptr;     ///< `intensity`, float32
  const std::vector<float>* time = nullptr;          ///< `t`, float32 (seconds, e.g. after a scan's reference time)
  const std::vector<std::uint8_t>* label = nullptr;  ///< `label`, uint8 (e.g. a material code)
  /** An organised cloud of width x height points (row-major); 0 x 0: unorganised (width = points, height 1). */
  std::size_t width = 0, height = 0;
};

/** Writes \p points (and \p fields) to \p path as a binary PCD; `viewpoint` is the PCD VIEWPOINT line's 7 numbers
 *  (tx ty tz qw qx qy qz). \throws InvalidInputError (a field's count, width x height), IOError. */
void writePointsPCD(const std::string& path, const PointMatrix& points, const PcdPointFields& fields = {},
                    const std::vector<double>& viewpoint = {0, 0, 0, 1, 0, 0, 0});

/** The same PCD as bytes (for tests and in-memory pipelines). */
std::string encodePointsPCD(const PointMatrix& points, const PcdPointFields& fields = {},
                            const std::vector<double>& viewpoint = {0, 0, 0, 1, 0, 0, 0});

}  // namespace io
}  // namespace pcl_hfl
