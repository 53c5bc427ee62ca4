// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/terrain.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

Terrain::Terrain(double size_x, double size_y, double spacing) : spacing_(spacing) {
  if (!(size_x > 0) || !(size_y > 0) || !(spacing > 0))
    throw InvalidInputError("Terrain: sizes and spacing must be positive");
  nx_ = static_cast<int>(std::ceil(size_x / spacing - 1e-9)) + 1;
  ny_ = static_cast<int>(std::ceil(size_y / spacing - 1e-9)) + 1;
  heights_.assign(static_cast<std::size_t>(nx_) * ny_, 0.0f);
  cells_.assign(static_cast<std::size_t>(nx_ - 1) * (ny_ - 1), Material::kSoil);
}

void Terrain::cellOf(double x, double y, int& i, int& j, double& u, double& v) const {
  const double gx = std::clamp(x / spacing_, 0.0, static_cast<double>(nx_ - 1));
  const double gy = std::clamp(y / spacing_, 0.0, static_cast<double>(ny_ - 1));
  i = std::min(static_cast<int>(gx), nx_ - 2);
  j = std::min(static_cast<int>(gy), ny_ - 2);
  u = gx - i;
  v = gy - j;
}

double Terrain::getHeight(double x, double y) const {
  int i, j;
  double u, v;
  cellOf(x, y, i, j, u, v);
  const double h00 = getNodeHeight(i, j), h10 = getNodeHeight(i + 1, j);
  const double h01 = getNodeHeight(i, j + 1), h11 = getNodeHeight(i + 1, j + 1);
  // Triangles (00, 10, 01) and (11, 01, 10): Embree's split of a grid quad.
  return u + v <= 1.0 ? h00 + u * (h10 - h00) + v * (h01 - h00)
                      : h11 + (1.0 - u) * (h01 - h11) + (1.0 - v) * (h10 - h11);
}

Material Terrain::getSurface(double x, double y) const {
  int i, j;
  double u, v;
  cellOf(x, y, i, j, u, v);
  return getCellMaterial(i, j);
}

Eigen::Vector3d Terrain::getNormal(double x, double y) const {
  int i, j;
  double u, v;
  cellOf(x, y, i, j, u, v);
  const double h00 = getNodeHeight(i, j), h10 = getNodeHeight(i + 1, j);
  const double h01 = getNodeHeight(i, j + 1), h11 = getNodeHeight(i + 1, j + 1);
  const double dx = u + v <= 1.0 ? h10 - h00 : h11 - h01;
  const double dy = u + v <= 1.0 ? h01 - h00 : h11 - h10;
  return Eigen::Vector3d(-dx / spacing_, -dy / spacing_, 1.0).normalized();
}

Eigen::Vector2f Terrain::getHeightRange() const {
  const auto mm = std::minmax_element(heights_.begin(), heights_.end());
  return heights_.empty() ? Eigen::Vector2f::Zero() : Eigen::Vector2f(*mm.first, *mm.second);
}

void Terrain::paintPolyline(const std::vector<Eigen::Vector2d>& points, double half_width, Material m) {
  for (std::size_t k = 0; k + 1 < points.size(); ++k) {
    const Eigen::Vector2d a = points[k], b = points[k + 1];
    const Eigen::Vector2d lo = a.cwiseMin(b).array() - half_width, hi = a.cwiseMax(b).array() + half_width;
    const int i0 = std::max(0, static_cast<int>(std::floor(lo.x() / spacing_)));
    const int j0 = std::max(0, static_cast<int>(std::floor(lo.y() / spacing_)));
    const int i1 = std::min(nx_ - 2, static_cast<int>(std::floor(hi.x() / spacing_)));
    const int j1 = std::min(ny_ - 2, static_cast<int>(std::floor(hi.y() / spacing_)));
    const Eigen::Vector2d ab = b - a;
    const double len2 = std::max(ab.squaredNorm(), 1e-12);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const Eigen::Vector2d c((i + 0.5) * spacing_, (j + 0.5) * spacing_);
        const double t = std::clamp((c - a).dot(ab) / len2, 0.0, 1.0);
        if ((a + t * ab - c).norm() <= half_width) setCellMaterial(i, j, m);
      }
  }
}

Terrain::Patch Terrain::patchFor(const Eigen::AlignedBox2d& region) const {
  Patch p;
  if (nx_ < 2 || region.isEmpty()) return p;
  const int i0 = std::max(0, static_cast<int>(std::floor(region.min().x() / spacing_)));
  const int j0 = std::max(0, static_cast<int>(std::floor(region.min().y() / spacing_)));
  const int i1 = std::min(nx_ - 2, static_cast<int>(std::floor(region.max().x() / spacing_)));
  const int j1 = std::min(ny_ - 2, static_cast<int>(std::floor(region.max().y() / spacing_)));
  if (i0 > i1 || j0 > j1) return p;
  p.i0 = i0;
  p.j0 = j0;
  p.width = i1 - i0 + 2;
  p.height = j1 - j0 + 2;
  return p;
}

}  // namespace simulation
}  // namespace pcl_hfl
