// SPDX-License-Identifier: BSD-3-Clause
// VoxelDownsample (Open3D voxel_down_sample semantics) and PointNetVladNormalization, on hand-computed clouds; their
// PointMatrix cores against the PCL adapters on random clouds, and the cores' edge cases.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <pcl/point_types.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/pointnetvlad_normalization.h>
#include <pcl_hfl/filters/voxel_downsample.h>
#include <pcl_hfl/point_matrix.h>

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

// ---- the cores against the adapters -----------------------------------------------------------------------------

/** 5000 points over 40 x 40 x 10 m (a few NaN among them, and a far outlier), the same draws for every point type. */
template <typename PointT>
typename pcl::PointCloud<PointT>::Ptr randomCloud(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-20.0f, 20.0f);
  typename pcl::PointCloud<PointT>::Ptr c(new pcl::PointCloud<PointT>);
  for (int i = 0; i < 5000; ++i) {
    PointT p;
    p.x = u(rng);
    p.y = u(rng);
    p.z = 0.25f * u(rng);
    if (i % 997 == 5) p.y = std::numeric_limits<float>::quiet_NaN();
    if (i == 4321) p.x = 300.0f;  // outside PointNetVLAD's unit box
    c->push_back(p);
  }
  return c;
}

void setIntensity(pcl::PointXYZ&, float) {}
void setIntensity(pcl::PointXYZI& p, float v) { p.intensity = v; }

template <typename PointT>
class Cores : public ::testing::Test {};
using CorePointTypes = ::testing::Types<pcl::PointXYZ, pcl::PointXYZI>;
TYPED_TEST_SUITE(Cores, CorePointTypes);

/** The rows a PCL cloud gives the cores: every point of \p indices (all without), non-finite ones included. */
template <typename PointT>
pcl_hfl::PointMatrix rowsOf(const pcl::PointCloud<PointT>& c, const pcl::Indices* indices = nullptr) {
  const std::size_t n = indices ? indices->size() : c.size();
  pcl_hfl::PointMatrix m(static_cast<Eigen::Index>(n), 3);
  for (std::size_t i = 0; i < n; ++i) {
    const PointT& p = c[indices ? static_cast<std::size_t>((*indices)[i]) : i];
    m.row(static_cast<Eigen::Index>(i)) << p.x, p.y, p.z;
  }
  return m;
}

template <typename PointT>
void expectSameXyz(const pcl::PointCloud<PointT>& adapter, const pcl_hfl::PointMatrix& core) {
  ASSERT_EQ(static_cast<Eigen::Index>(adapter.size()), core.rows());
  for (std::size_t k = 0; k < adapter.size(); ++k) {
    const auto row = static_cast<Eigen::Index>(k);
    ASSERT_EQ(adapter[k].x, core(row, 0)) << k;
    ASSERT_EQ(adapter[k].y, core(row, 1)) << k;
    ASSERT_EQ(adapter[k].z, core(row, 2)) << k;
  }
}

TYPED_TEST(Cores, VoxelAdapterEqualsTheCore) {
  using PointT = TypeParam;
  auto c = randomCloud<PointT>(11);
  for (std::size_t i = 0; i < c->size(); ++i) setIntensity((*c)[i], static_cast<float>(i % 7));
  pcl::IndicesPtr every_other(new pcl::Indices);
  for (int i = 1; i < static_cast<int>(c->size()); i += 2) every_other->push_back(i);
  for (const double leaf : {0.3, 0.8, 2.5}) {
    pcl_hfl::VoxelDownsample<PointT> f;
    f.setLeafSize(leaf);
    f.setInputCloud(c);
    pcl::PointCloud<PointT> out;
    f.filter(out);
    std::vector<std::int64_t> voxel_of;
    const pcl_hfl::PointMatrix core = pcl_hfl::voxelDownsample(rowsOf(*c), leaf, &voxel_of);
    EXPECT_GT(core.rows(), 100);
    expectSameXyz(out, core);
    // voxel_of: -1 exactly for the non-finite rows; every output row is some point's voxel.
    std::vector<bool> hit(static_cast<std::size_t>(core.rows()), false);
    for (std::size_t i = 0; i < voxel_of.size(); ++i) {
      EXPECT_EQ(voxel_of[i] < 0, !std::isfinite((*c)[i].y)) << i;
      if (voxel_of[i] >= 0) hit[static_cast<std::size_t>(voxel_of[i])] = true;
    }
    EXPECT_EQ(std::count(hit.begin(), hit.end(), false), 0);
    f.setIndices(every_other);
    f.filter(out);
    expectSameXyz(out, pcl_hfl::voxelDownsample(rowsOf(*c, every_other.get()), leaf));
  }
}

TYPED_TEST(Cores, PointNetVladAdapterEqualsTheCore) {
  using PointT = TypeParam;
  auto c = randomCloud<PointT>(12);
  pcl_hfl::PointNetVladNormalization<PointT> f(true);
  f.setInputCloud(c);
  pcl::PointCloud<PointT> out;
  f.filter(out);
  pcl_hfl::PointNetVladTransform t;
  std::vector<Eigen::Index> kept;
  const pcl_hfl::PointMatrix core = pcl_hfl::normalizePointNetVlad(rowsOf(*c), &t, &kept);
  expectSameXyz(out, core);
  EXPECT_EQ(f.getCentroid(), t.centroid);
  EXPECT_EQ(f.getScale(), t.scale);
  // Removed: the complement of the kept rows (the NaN points and those outside the unit box), in order.
  pcl::Indices removed;
  std::size_t next = 0;
  for (int i = 0; i < static_cast<int>(c->size()); ++i)
    if (next < kept.size() && kept[next] == i)
      ++next;
    else
      removed.push_back(i);
  EXPECT_EQ(*f.getRemovedIndices(), removed);
  EXPECT_GT(removed.size(), 5u);  // the NaN points, the outlier and the corners of the box
  EXPECT_LE(core.cwiseAbs().maxCoeff(), 1.0f);
}

TEST(Cores, EmptyNonFiniteAndSinglePointInputs) {
  using pcl_hfl::InvalidInputError;
  using pcl_hfl::PointMatrix;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<std::int64_t> voxel_of{7};
  EXPECT_EQ(pcl_hfl::voxelDownsample(PointMatrix(), 0.8, &voxel_of).rows(), 0);
  EXPECT_TRUE(voxel_of.empty());
  PointMatrix all_nan(2, 3);
  all_nan << nan, 0, 0, 0, 0, nan;
  EXPECT_EQ(pcl_hfl::voxelDownsample(all_nan, 0.8, &voxel_of).rows(), 0);
  EXPECT_EQ(voxel_of, (std::vector<std::int64_t>{-1, -1}));
  PointMatrix one(1, 3);
  one << 1.5f, -2.25f, 3.0f;
  EXPECT_EQ(pcl_hfl::voxelDownsample(one, 0.8), one);
  PointMatrix one_and_nan(2, 3);
  one_and_nan << nan, 0, 0, 1.5f, -2.25f, 3.0f;
  EXPECT_EQ(pcl_hfl::voxelDownsample(one_and_nan, 0.8, &voxel_of), one);
  EXPECT_EQ(voxel_of, (std::vector<std::int64_t>{-1, 0}));
  // Nothing to normalize, or no scale: typed errors (the adapter's PCL_ERROR and empty output are checked above).
  EXPECT_THROW(pcl_hfl::normalizePointNetVlad(PointMatrix()), InvalidInputError);
  EXPECT_THROW(pcl_hfl::normalizePointNetVlad(all_nan), InvalidInputError);
  EXPECT_THROW(pcl_hfl::normalizePointNetVlad(one), InvalidInputError);
  EXPECT_THROW(pcl_hfl::normalizePointNetVlad(one_and_nan), InvalidInputError);
  PointMatrix two(3, 3);
  two << 0, 0, 0, nan, nan, nan, 2, 0, 0;
  std::vector<Eigen::Index> kept;
  pcl_hfl::PointNetVladTransform t;
  const PointMatrix n = pcl_hfl::normalizePointNetVlad(two, &t, &kept);  // centroid (1, 0, 0), scale 0.5
  EXPECT_EQ(kept, (std::vector<Eigen::Index>{0, 2}));
  EXPECT_EQ(t.centroid, Eigen::Vector3d(1, 0, 0));
  EXPECT_EQ(t.scale, 0.5);
  ASSERT_EQ(n.rows(), 2);
  EXPECT_EQ(n(0, 0), -0.5f);
  EXPECT_EQ(n(1, 0), 0.5f);
  // The adapters on a single point: its own voxel; no scale, so PCL_ERROR and an empty output.
  Cloud out;
  EXPECT_EQ(voxelise(cloudOf({{1.5f, -2.25f, 3.0f}}), 0.8).size(), 1u);
  pcl_hfl::PointNetVladNormalization<pcl::PointXYZ> f;
  f.setInputCloud(cloudOf({{1.5f, -2.25f, 3.0f}}));
  f.filter(out);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(f.getScale(), 1.0);
}

TEST(Cores, LeafSizeThatIsNotPositiveIsATypedError) {
  const pcl_hfl::PointMatrix m = pcl_hfl::PointMatrix::Zero(2, 3);
  for (const double leaf : {0.0, -1.0, -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                            std::numeric_limits<double>::quiet_NaN()})
    EXPECT_THROW(pcl_hfl::voxelDownsample(m, leaf), pcl_hfl::InvalidInputError) << leaf;
  pcl_hfl::PointMatrix wide(2, 3);
  wide << 0, 0, 0, 1e9f, 0, 0;
  EXPECT_THROW(pcl_hfl::voxelDownsample(wide, 1e-3), pcl_hfl::InvalidInputError);  // indices overflow 32 bits
  EXPECT_TRUE(voxelise(cloudOf({{0, 0, 0}}), std::numeric_limits<double>::quiet_NaN()).empty());
}

}  // namespace
