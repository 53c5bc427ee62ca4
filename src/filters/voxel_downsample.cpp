// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/filters/voxel_downsample_core.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>
#include <vector>

#include <pcl/impl/instantiate.hpp>
#include <pcl/point_types.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/impl/voxel_downsample.hpp>

namespace pcl_hfl {

PointMatrix voxelDownsample(const PointMatrix& points, double leaf_size, std::vector<std::int64_t>* voxel_of) {
  if (!(leaf_size > 0.0) || !std::isfinite(leaf_size))
    throw InvalidInputError("the leaf size must be positive (got " + std::to_string(leaf_size) + ")");
  const Eigen::Index n = points.rows();
  if (voxel_of) voxel_of->assign(static_cast<std::size_t>(n), -1);
  const auto finite = [&](Eigen::Index i) {
    return std::isfinite(points(i, 0)) && std::isfinite(points(i, 1)) && std::isfinite(points(i, 2));
  };
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!finite(i)) continue;
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], static_cast<double>(points(i, a)));
      hi[a] = std::max(hi[a], static_cast<double>(points(i, a)));
    }
  }
  if (!(lo[0] <= hi[0])) return PointMatrix();  // no finite point
  double origin[3];
  for (int a = 0; a < 3; ++a) {
    origin[a] = lo[a] - 0.5 * leaf_size;
    // Open3D's own overflow check: the grid's extent in voxels must fit an int.
    if ((hi[a] + 0.5 * leaf_size - origin[a]) > leaf_size * std::numeric_limits<std::int32_t>::max())
      throw InvalidInputError("leaf size " + std::to_string(leaf_size) + " is too small for the cloud's extent");
  }

  struct Sum {
    double xyz[3] = {0.0, 0.0, 0.0};
    std::size_t count = 0;
  };
  std::vector<Sum> voxels;
  // Voxel indices are >= 0 (the grid starts below the minimum) and fit 32 bits: (x, y) share one word.
  struct Key {
    std::int64_t a, b;
    bool operator==(const Key& o) const { return a == o.a && b == o.b; }
  };
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      return static_cast<std::size_t>(k.a * 0x9E3779B97F4A7C15ULL ^ (k.b + 0x632BE59BD9B4E019ULL + (k.a << 6)));
    }
  };
  std::unordered_map<Key, std::size_t, KeyHash> slot;
  slot.reserve(static_cast<std::size_t>(n) / 4 + 16);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!finite(i)) continue;
    const double c[3] = {points(i, 0), points(i, 1), points(i, 2)};
    std::int64_t v[3];
    for (int a = 0; a < 3; ++a) v[a] = static_cast<std::int64_t>(std::floor((c[a] - origin[a]) / leaf_size));
    const Key key{(v[0] << 32) | (v[1] & 0xffffffffLL), v[2]};
    const auto it = slot.emplace(key, voxels.size());
    if (it.second) voxels.emplace_back();
    Sum& voxel = voxels[it.first->second];
    for (int a = 0; a < 3; ++a) voxel.xyz[a] += c[a];
    ++voxel.count;
    if (voxel_of) (*voxel_of)[static_cast<std::size_t>(i)] = static_cast<std::int64_t>(it.first->second);
  }
  PointMatrix means(static_cast<Eigen::Index>(voxels.size()), 3);
  for (std::size_t k = 0; k < voxels.size(); ++k) {
    const double count = static_cast<double>(voxels[k].count);
    for (int a = 0; a < 3; ++a) means(static_cast<Eigen::Index>(k), a) = static_cast<float>(voxels[k].xyz[a] / count);
  }
  return means;
}

}  // namespace pcl_hfl

PCL_INSTANTIATE(VoxelDownsample, (pcl::PointXYZ)(pcl::PointXYZI)(pcl::PointXYZRGB))
