// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file point_matrix.h The point matrix every stage of the pipeline takes (PCL-free, so the octree, the readers and
 *  the filters' cores need no PCL), and the one conversion from any cloud with x, y, z fields. */
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

namespace pcl_hfl {

/** N x 3 float points, row-major (the layout of a torch (N,3) tensor). */
using PointMatrix = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

/** A read-only N x 3 view of float rows with any row stride: binds a PointMatrix without a copy, and rows that live
 *  elsewhere (the x, y, z of a numpy (N, k >= 3) float32 array, python/) through an Eigen::Map. */
using PointMatrixView = Eigen::Ref<const PointMatrix, 0, Eigen::OuterStride<>>;

/** Finite x, y, z of (the indexed part of) a cloud: any container with size() and operator[] whose points have x, y,
 *  z members, e.g. pcl::PointCloud<PointT> with pcl::Indices. Non-finite points are skipped. */
template <typename CloudT, typename IndexT = int>
PointMatrix toPointMatrix(const CloudT& cloud, const std::vector<IndexT>* indices = nullptr) {
  const std::size_t n = indices ? indices->size() : cloud.size();
  PointMatrix m(static_cast<Eigen::Index>(n), 3);
  Eigen::Index rows = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& p = cloud[indices ? static_cast<std::size_t>((*indices)[i]) : i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    m.row(rows++) << p.x, p.y, p.z;
  }
  m.conservativeResize(rows, 3);
  return m;
}

}  // namespace pcl_hfl
