// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <vector>

#include <pcl/common/centroid.h>
#include <pcl/common/point_tests.h>
#include <pcl/console/print.h>

#include <pcl_hfl/filters/voxel_downsample.h>

namespace pcl_hfl {

template <typename PointT>
void VoxelDownsample<PointT>::applyFilter(PointCloud& output) {
  output.clear();
  output.is_dense = true;
  if (!(leaf_size_ > 0.0) || !std::isfinite(leaf_size_)) {
    PCL_ERROR("[pcl_hfl::%s::applyFilter] The leaf size must be positive (got %g).\n", filter_name_.c_str(), leaf_size_);
    return;
  }
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (const auto i : *indices_) {
    const PointT& p = (*input_)[i];
    if (!pcl::isXYZFinite(p)) continue;
    const double c[3] = {p.x, p.y, p.z};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], c[a]);
      hi[a] = std::max(hi[a], c[a]);
    }
  }
  if (!(lo[0] <= hi[0])) return;  // no finite point
  double origin[3];
  for (int a = 0; a < 3; ++a) {
    origin[a] = lo[a] - 0.5 * leaf_size_;
    // Open3D's own overflow check: the grid's extent in voxels must fit an int.
    if ((hi[a] + 0.5 * leaf_size_ - origin[a]) > leaf_size_ * std::numeric_limits<std::int32_t>::max()) {
      PCL_ERROR("[pcl_hfl::%s::applyFilter] Leaf size %g is too small for the cloud's extent.\n",
                filter_name_.c_str(), leaf_size_);
      return;
    }
  }

  struct Voxel {
    double sum[3] = {0.0, 0.0, 0.0};
    std::size_t count = 0;
    pcl::CentroidPoint<PointT> fields;
  };
  std::vector<Voxel> voxels;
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
  slot.reserve(indices_->size() / 4 + 16);
  for (const auto i : *indices_) {
    const PointT& p = (*input_)[i];
    if (!pcl::isXYZFinite(p)) continue;
    const double c[3] = {p.x, p.y, p.z};
    std::int64_t v[3];
    for (int a = 0; a < 3; ++a) v[a] = static_cast<std::int64_t>(std::floor((c[a] - origin[a]) / leaf_size_));
    const Key key{(v[0] << 32) | (v[1] & 0xffffffffLL), v[2]};
    const auto it = slot.emplace(key, voxels.size());
    if (it.second) voxels.emplace_back();
    Voxel& voxel = voxels[it.first->second];
    for (int a = 0; a < 3; ++a) voxel.sum[a] += c[a];
    ++voxel.count;
    voxel.fields.add(p);
  }
  output.resize(voxels.size());
  for (std::size_t k = 0; k < voxels.size(); ++k) {
    PointT& out = output[k];
    voxels[k].fields.get(out);
    const double n = static_cast<double>(voxels[k].count);
    out.x = static_cast<float>(voxels[k].sum[0] / n);
    out.y = static_cast<float>(voxels[k].sum[1] / n);
    out.z = static_cast<float>(voxels[k].sum[2] / n);
  }
  output.width = static_cast<std::uint32_t>(output.size());
  output.height = 1;
}

}  // namespace pcl_hfl

#define PCL_INSTANTIATE_VoxelDownsample(T) template class pcl_hfl::VoxelDownsample<T>;
