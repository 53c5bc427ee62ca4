// SPDX-License-Identifier: BSD-3-Clause
// VoxelDownsample (Open3D voxel_down_sample semantics) and PointNetVladNormalization, on hand-computed clouds.
#include <array>
#include <cmath>
#include <limits>

#include <gtest/gtest.h>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/pointnetvlad_normalization.h>
#include <pcl_hfl/filters/voxel_downsample.h>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

Cloud::Ptr cloudOf(const std::vector<std::array<float, 3>>& pts) {
  Cloud::Ptr c(new Cloud);
  for (const auto& p : pts) c->push_back(pcl::PointXYZ(p[0], p[1], p[2]));
  return c;
}

Cloud voxelise(const Cloud::Ptr& in, double leaf, const pcl::IndicesPtr& indices = nullptr) {
  pcl_hfl::VoxelDownsample<pcl::PointXYZ> f;
  f.setLeafSize(leaf);
  f.setInputCloud(in);
  if (indices) f.setIndices(indices);
  Cloud out;
  f.filter(out);
  return out;
}

TEST(VoxelDownsample, GridStartsHalfAVoxelBelowTheMinimum) {
  // leaf 1, min x = 0: origin -0.5, so the voxels are [-0.5, 0.5), [0.5, 1.5), [1.5, 2.5). An origin-aligned grid
  // (pcl::VoxelGrid) would group {0, 0.1, 0.5} and {1.4, 1.6} instead.
  const Cloud out = voxelise(cloudOf({{0, 0, 0}, {0.1f, 0, 0}, {0.5f, 0, 0}, {1.4f, 0, 0}, {1.6f, 0, 0}}), 1.0);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_FLOAT_EQ(out[0].x, 0.05f);
  EXPECT_FLOAT_EQ(out[1].x, 0.95f);
  EXPECT_FLOAT_EQ(out[2].x, 1.6f);
  for (const auto& p : out) EXPECT_EQ(p.y, 0.0f);
  EXPECT_EQ(out.width, 3u);
  EXPECT_EQ(out.height, 1u);
}

TEST(VoxelDownsample, ThreeAxesWithNegativeCoordinatesInFirstPointOrder) {
  // leaf 0.5, min (-1, -2, 3): origin (-1.25, -2.25, 2.75). (p - origin) / 0.5:
  //   A (-1, -2, 3)         -> (0.5, 0.5, 0.5) -> voxel (0, 0, 0)
  //   B (-0.9, -1.9, 3.1)   -> (0.7, 0.7, 0.7) -> (0, 0, 0)
  //   C (0, -2, 3)          -> (2.5, 0.5, 0.5) -> (2, 0, 0)
  //   D (-1, -2, 3.4)       -> (0.5, 0.5, 1.3) -> (0, 0, 1)
  //   E (0.1, -1.95, 3.05)  -> (2.7, 0.6, 0.6) -> (2, 0, 0)
  // Voxels in order of their first point: {A, B}, {C, E}, {D}. (floor(p / 0.5) would merge D with A and B.)
  const Cloud out = voxelise(
      cloudOf({{-1, -2, 3}, {-0.9f, -1.9f, 3.1f}, {0, -2, 3}, {-1, -2, 3.4f}, {0.1f, -1.95f, 3.05f}}), 0.5);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0].x, static_cast<float>((-1.0 + double(-0.9f)) / 2));
  EXPECT_EQ(out[0].y, static_cast<float>((-2.0 + double(-1.9f)) / 2));
  EXPECT_EQ(out[0].z, static_cast<float>((3.0 + double(3.1f)) / 2));
  EXPECT_EQ(out[1].x, static_cast<float>((0.0 + double(0.1f)) / 2));
  EXPECT_EQ(out[1].y, static_cast<float>((-2.0 + double(-1.95f)) / 2));
  EXPECT_EQ(out[1].z, static_cast<float>((3.0 + double(3.05f)) / 2));
  EXPECT_EQ(out[2].x, -1.0f);
  EXPECT_EQ(out[2].z, 3.4f);
}

TEST(VoxelDownsample, MeansAreAccumulatedInDouble) {
  // 1000 copies of a large coordinate: a float running sum drifts, a double one is exact.
  Cloud::Ptr c(new Cloud);
  for (int i = 0; i < 1000; ++i) c->push_back(pcl::PointXYZ(10000.1f, -5000.3f, 77.7f));
  const Cloud out = voxelise(c, 0.8);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].x, 10000.1f);
  EXPECT_EQ(out[0].y, -5000.3f);
  EXPECT_EQ(out[0].z, 77.7f);
}

TEST(VoxelDownsample, OtherFieldsAreAveraged) {
  pcl::PointCloud<pcl::PointXYZI>::Ptr c(new pcl::PointCloud<pcl::PointXYZI>);
  pcl::PointXYZI a, b;
  a.x = 0; a.y = 0; a.z = 0; a.intensity = 10;
  b.x = 0.2f; b.y = 0; b.z = 0; b.intensity = 30;
  c->push_back(a);
  c->push_back(b);
  pcl_hfl::VoxelDownsample<pcl::PointXYZI> f;
  f.setLeafSize(1.0);
  f.setInputCloud(c);
  pcl::PointCloud<pcl::PointXYZI> out;
  f.filter(out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_FLOAT_EQ(out[0].intensity, 20.0f);
  EXPECT_FLOAT_EQ(out[0].x, 0.1f);
}

TEST(VoxelDownsample, IndicesAndNonFinitePointsDecideTheGrid) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // Only indices 1..3 count: min x = 0.6 (the -10 outside the indices and the NaN do not move the origin), origin
  // 0.1: 0.6 -> voxel 0, 1.0 -> voxel 0 (0.9), 1.2 -> voxel 1 (1.1).
  Cloud::Ptr c = cloudOf({{-10, 0, 0}, {0.6f, 0, 0}, {1.0f, 0, 0}, {nan, 0, 0}, {1.2f, 0, 0}});
  pcl::IndicesPtr idx(new pcl::Indices{1, 2, 3, 4});
  const Cloud out = voxelise(c, 1.0, idx);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FLOAT_EQ(out[0].x, 0.8f);
  EXPECT_FLOAT_EQ(out[1].x, 1.2f);
  EXPECT_TRUE(out.is_dense);
}

TEST(VoxelDownsample, BadLeafSizeGivesAnEmptyOutput) {
  Cloud::Ptr c = cloudOf({{0, 0, 0}, {1, 1, 1}});
  EXPECT_TRUE(voxelise(c, 0.0).empty());
  EXPECT_TRUE(voxelise(c, -1.0).empty());
  EXPECT_TRUE(voxelise(cloudOf({{0, 0, 0}, {1e9f, 0, 0}}), 1e-3).empty());  // indices overflow 32 bits
  EXPECT_TRUE(voxelise(Cloud::Ptr(new Cloud), 1.0).empty());
}

TEST(PointNetVladNormalization, CentroidMeanDistanceAndMask) {
  // Four points at 0 and one at 10: centroid 2, mean distance (4 * 2 + 8) / 5 = 3.2, scale 0.5 / 3.2 = 0.15625.
  // 0 -> -0.3125 (kept), 10 -> 1.25 (masked out).
  Cloud::Ptr c = cloudOf({{0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {10, 0, 0}});
  pcl_hfl::PointNetVladNormalization<pcl::PointXYZ> f(true);
  f.setInputCloud(c);
  Cloud out;
  f.filter(out);
  EXPECT_DOUBLE_EQ(f.getCentroid().x(), 2.0);
  EXPECT_DOUBLE_EQ(f.getScale(), 0.15625);
  ASSERT_EQ(out.size(), 4u);
  for (const auto& p : out) EXPECT_EQ(p.x, -0.3125f);
  ASSERT_EQ(f.getRemovedIndices()->size(), 1u);
  EXPECT_EQ((*f.getRemovedIndices())[0], 4);
}

TEST(PointNetVladNormalization, SymmetricCloudAndDegenerateInput) {
  // (±2, 0, 0), (0, ±2, 0), (0, 0, 0): centroid 0, mean distance 8 / 5 = 1.6, scale 0.3125.
  Cloud::Ptr c = cloudOf({{2, 0, 0}, {-2, 0, 0}, {0, 2, 0}, {0, -2, 0}, {0, 0, 0}});
  pcl_hfl::PointNetVladNormalization<pcl::PointXYZ> f;
  f.setInputCloud(c);
  Cloud out;
  f.filter(out);
  ASSERT_EQ(out.size(), 5u);
  EXPECT_FLOAT_EQ(out[0].x, 0.625f);
  EXPECT_FLOAT_EQ(out[3].y, -0.625f);
  f.setInputCloud(cloudOf({{1, 1, 1}, {1, 1, 1}}));
  f.filter(out);
  EXPECT_TRUE(out.empty());
}

}  // namespace
