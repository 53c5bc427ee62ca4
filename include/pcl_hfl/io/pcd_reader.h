// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pcd_reader.h Read the XYZ of any PCD layout PCL reads (ascii incl. v0.5, binary, binary_compressed, extra
 *  fields, xyz anywhere, organised clouds with NaNs, any numeric field type) into a float32 point matrix. The values
 *  are those PCL 1.13's reader gives (the PcdReader tests of test_preprocessing compare them), decoded here so that
 *  reading a cloud does not load libpcl_io and the ~40 VTK libraries behind it (docs/architecture.md, "Start-up
 *  cost"). */
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace io {

struct PcdReadOptions {
  /** When some |coordinate| exceeds this (UTM-sized clouds), points are re-centred on their bounding-box centre in
   *  double precision before conversion to float32, so no further precision is lost. The offset is reported in
   *  LoadedCloud::origin. Clouds below the threshold are returned bit-exact, as the official loader gives them. */
  double recentre_threshold = 1.0e5;
};

struct LoadedCloud {
  PointMatrix points;                               ///< finite points, file order
  std::size_t num_in_file = 0;                      ///< width*height
  std::size_t num_non_finite = 0;                   ///< dropped points with a NaN/Inf coordinate
  Eigen::Vector3d origin = Eigen::Vector3d::Zero(); ///< subtracted offset (non-zero only when re-centred)
};

/** What a PCD's header says, once the file is checked against it. */
struct PcdInfo {
  std::string data_kind;          ///< ascii, binary or binary_compressed
  std::size_t points = 0;         ///< WIDTH x HEIGHT
  std::uint64_t data_offset = 0;  ///< where the data starts
  std::size_t point_step = 0;     ///< bytes per point record
};

/** Checks a PCD's header, and its data against it (sizes; every ascii line), without decoding points.
 *  \throws as loadPointsPCD. */
PcdInfo readPcdInfo(const std::string& path);

/** \throws IOError if the file cannot be read, FormatError if it is not a PCD or lacks x, y or z. */
LoadedCloud loadPointsPCD(const std::string& path, const PcdReadOptions& options = PcdReadOptions());

/** The finite x, y, z of a PCD, in double and file order, handed to \p chunk at most \p chunk_points at a time:
 *  binary and ascii files are read piece by piece, so memory holds one chunk however large the file is (a multi-GB
 *  aerial map). binary_compressed files have no random access and are loaded whole first. \return the number of
 *  points in the file (finite or not). \throws as loadPointsPCD. */
std::size_t streamPointsPCD(const std::string& path, std::size_t chunk_points,
                            const std::function<void(const std::vector<Eigen::Vector3d>&)>& chunk);

}  // namespace io
}  // namespace pcl_hfl
