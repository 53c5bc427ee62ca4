// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file rotation.h Turning clouds about z: the official augmentation's rotation (training) and the rotated-query
 *  tests of describing and validation (`pcl_hfl_describe --yaw-seed`, `pcl_hfl_train --val-rotate-queries`). */
#include <cstdint>
#include <vector>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {

/** Rotation by \p theta radians about z, applied as the official `p @ R` (R = expm(theta * skew(z))). */
void rotateAboutZ(PointMatrix& points, double theta);

/** \p n yaws drawn uniformly from [-pi, pi) by a generator seeded with \p seed, in order: item i always gets the i-th
 *  draw, so every validation (or a run on the same list) turns each item by the same yaw again. */
std::vector<double> seededYaws(std::size_t n, std::uint64_t seed);

}  // namespace pcl_hfl
