// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/filters/pointnetvlad_normalization_core.h>

#include <cmath>

#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/impl/pointnetvlad_normalization.hpp>

namespace pcl_hfl {

PointMatrix normalizePointNetVlad(const PointMatrix& points, PointNetVladTransform* transform,
                                  std::vector<Eigen::Index>* kept) {
  if (transform) *transform = PointNetVladTransform();
  if (kept) kept->clear();
  const Eigen::Index rows = points.rows();
  const auto finite = [&](Eigen::Index i) {
    return std::isfinite(points(i, 0)) && std::isfinite(points(i, 1)) && std::isfinite(points(i, 2));
  };
  const auto xyz = [&](Eigen::Index i) { return Eigen::Vector3d(points(i, 0), points(i, 1), points(i, 2)); };
  std::size_t n = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (Eigen::Index i = 0; i < rows; ++i)
    if (finite(i)) {
      sum += xyz(i);
      ++n;
    }
  if (n == 0) throw InvalidInputError("no finite point to normalize");
  const Eigen::Vector3d centroid = sum / static_cast<double>(n);
  double distance = 0.0;
  for (Eigen::Index i = 0; i < rows; ++i)
    if (finite(i)) distance += (xyz(i) - centroid).norm();
  distance /= static_cast<double>(n);
  if (!(distance > 0.0)) throw InvalidInputError("all points coincide: no scale to normalize by");
  const double scale = 0.5 / distance;
  PointMatrix out(static_cast<Eigen::Index>(n), 3);
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < rows; ++i) {
    if (!finite(i)) continue;
    const Eigen::Vector3d q = scale * (xyz(i) - centroid);
    if (q.cwiseAbs().maxCoeff() > 1.0) continue;
    out.row(k++) << static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z());
    if (kept) kept->push_back(i);
  }
  out.conservativeResize(k, 3);
  if (transform) *transform = {centroid, scale};
  return out;
}

}  // namespace pcl_hfl

PCL_INSTANTIATE(PointNetVladNormalization, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
