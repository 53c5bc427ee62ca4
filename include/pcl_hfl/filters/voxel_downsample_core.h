// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file voxel_downsample_core.h Open3D's `voxel_down_sample` on a PointMatrix, without PCL: the algorithm is compiled
 *  once, VoxelDownsample (voxel_downsample.h) is its thin pcl::Filter adapter, and the submap generator calls it on
 *  its points directly. */
#include <cstdint>
#include <vector>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {

/** The mean of the points of every occupied voxel, as Open3D's `PointCloud::VoxelDownSample` computes it: the grid
 *  starts half a voxel below the minimum of the points (origin = min − leaf/2 per axis, in double), a point falls in
 *  voxel floor((p − origin) / leaf), and the means are accumulated in double and stored as float. pcl::VoxelGrid
 *  aligns its grid at multiples of the leaf instead, so the two disagree on which points share a voxel.
 *
 *  Output rows: voxels in the order of their first point (Open3D's order is a hash map's, i.e. unspecified). Rows
 *  with a non-finite coordinate are skipped and do not move the grid; no finite row gives an empty result.
 *  \param voxel_of optional: for each input row, the output row of its voxel, or -1 for a skipped row (what the PCL
 *         adapter averages the other fields of a point type by).
 *  \throws InvalidInputError for a leaf size that is not positive and finite, or one so small for the points' extent
 *          that voxel indices overflow 32 bits (which Open3D refuses too). */
PointMatrix voxelDownsample(const PointMatrix& points, double leaf_size, std::vector<std::int64_t>* voxel_of = nullptr);

}  // namespace pcl_hfl
