#pragma once
/** \file pcd_writer.h Binary x y z PCD files, written atomically: submaps, map tiles and converted sequences, where a
 *  killed run must never leave a half-written cloud that a --resume would take for done. */
#include <string>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace io {

/** Writes \p points as `DATA binary` float32 x y z (VIEWPOINT identity) to `path`, atomically. \throws IOError. */
void writePointsPCD(const std::string& path, const PointMatrix& points);

}  // namespace io
}  // namespace pcl_hfl
