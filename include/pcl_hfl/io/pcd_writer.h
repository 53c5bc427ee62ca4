#pragma once
/** \file pcd_writer.h Writing point clouds as binary PCD (x y z [intensity] float32), atomically: the one writer of
 *  the clouds pcl_hfl makes (submaps, simulated scans, saved maps), readable by PCL and by loadPointsPCD. */
#include <string>
#include <vector>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace io {

/** Writes \p points (and, when given, one \p intensity per point) to \p path as a binary PCD; `viewpoint` is the
 *  PCD VIEWPOINT line's 7 numbers (tx ty tz qw qx qy qz). \throws InvalidInputError (intensity count), IOError. */
void writePointsPCD(const std::string& path, const PointMatrix& points, const std::vector<float>* intensity = nullptr,
                    const std::vector<double>& viewpoint = {0, 0, 0, 1, 0, 0, 0});

/** The same PCD as bytes (for tests and in-memory pipelines). */
std::string encodePointsPCD(const PointMatrix& points, const std::vector<float>* intensity = nullptr,
                            const std::vector<double>& viewpoint = {0, 0, 0, 1, 0, 0, 0});

}  // namespace io
}  // namespace pcl_hfl
