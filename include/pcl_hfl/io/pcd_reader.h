#pragma once
/** \file pcd_reader.h Read the XYZ of any PCD layout PCL reads (ascii incl. v0.5, binary, binary_compressed, extra
 *  fields, xyz anywhere, organised clouds with NaNs, any numeric field type) into a float32 point matrix. */
#include <cstddef>
#include <string>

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

/** \throws IOError if the file cannot be read, FormatError if it is not a PCD or lacks x, y or z. */
LoadedCloud loadPointsPCD(const std::string& path, const PcdReadOptions& options = PcdReadOptions());

}  // namespace io
}  // namespace pcl_hfl
