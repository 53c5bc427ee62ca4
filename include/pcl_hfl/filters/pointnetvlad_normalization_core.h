// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pointnetvlad_normalization_core.h The PointNetVLAD normalization (spec §7 step 6) on a PointMatrix, without
 *  PCL: the algorithm is compiled once, PointNetVladNormalization (pointnetvlad_normalization.h) is its thin
 *  pcl::Filter adapter, and the submap generator calls it on its points directly. */
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {

/** The similarity of one normalization: p' = scale (p − centroid), and p = p' / scale + centroid back. */
struct PointNetVladTransform {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  double scale = 1.0;
};

/** p' = s (p − c) with c the mean of the points and s = 0.5 / (mean distance of the points to c); then only the rows
 *  with every |p'| <= 1 are kept, in input order. Computed in double (the official code runs numpy float64), stored as
 *  float. Rows with a non-finite coordinate are skipped.
 *
 *  This is not the bounding-box normalization the network applies at load time (preprocessing.h, spec §2.2); the
 *  official CS-Wild-Places data went through both.
 *  \param transform optional: the centroid and scale used. \param kept optional: for each output row, its input row.
 *  \throws InvalidInputError when no row is finite or all finite rows coincide (no scale). */
PointMatrix normalizePointNetVlad(const PointMatrix& points, PointNetVladTransform* transform = nullptr,
                                  std::vector<Eigen::Index>* kept = nullptr);

}  // namespace pcl_hfl
