// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file loop_closure_files.h The files pcl_hfl_loops writes (formats: docs/loop_closure.md): a TSV of closures, a
 *  g2o pose graph of the keyframes and closures, and a bird's-eye picture of the trajectory with the closures. Each
 *  is written atomically. */
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/verification/loop_closure_detector.h>

namespace pcl_hfl {
namespace io {

/** One line per closure under a header: query, match (names), query_id, match_id, distance, fitness, rmse, then
 *  match_T_query as x y z qx qy qz qw. \p names has one entry per keyframe. \throws IOError, InvalidInputError. */
void writeLoopClosuresTsv(const std::string& path, const std::vector<LoopClosure>& closures,
                          const std::vector<std::string>& names);

/** A g2o pose graph: VERTEX_SE3:QUAT per keyframe when \p poses is not empty (map_T_sensor), and EDGE_SE3:QUAT
 *  match -> query per closure with match_T_query and the registration's information matrix in g2o's (x y z qx qy
 *  qz) error coordinates. Odometry edges are the caller's back end's. \throws IOError, InvalidInputError. */
void writeLoopClosuresG2o(const std::string& path, const std::vector<LoopClosure>& closures,
                          const std::vector<Eigen::Isometry3d>& poses);

/** A bird's-eye PNG of the trajectory (x, y of \p poses) with each closure drawn as a segment between its keyframes:
 *  green when \p correct says so, red when not, blue when \p correct is empty (not scored).
 *  \throws IOError, InvalidInputError (no poses). */
void writeLoopClosureMap(const std::string& path, const std::vector<LoopClosure>& closures,
                         const std::vector<Eigen::Isometry3d>& poses, const std::vector<bool>& correct,
                         const std::string& title);

}  // namespace io
}  // namespace pcl_hfl
