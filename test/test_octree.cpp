// SPDX-License-Identifier: BSD-3-Clause
// Octree structure checked against brute-force definitions, and its behaviour on edge-case input.
#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/octree/window_partition.h>

using pcl_hfl::Octree;
using pcl_hfl::PointMatrix;

namespace {

PointMatrix randomCloud(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  PointMatrix p(n, 3);
  for (int i = 0; i < n; ++i) {
    // a few clusters so that neighbourhoods are partly empty
    const float cx = (i % 3) * 0.5f - 0.5f;
    for (int a = 0; a < 3; ++a) p(i, a) = std::clamp(cx + 0.3f * u(rng), -1.f, 1.f);
  }
  return p;
}

TEST(Octree, NeighboursAndChildrenMatchBruteForce) {
  Octree octree(6);
  octree.build({randomCloud(3000, 1), randomCloud(500, 2)});
  for (int d = 1; d <= 6; ++d) {
    const auto& lv = octree.getLevel(d);
    std::map<std::tuple<int, int, int, int>, int> index;
    for (std::size_t i = 0; i < lv.size(); ++i)
      index[{lv.batch_id[i], lv.xyz[3 * i], lv.xyz[3 * i + 1], lv.xyz[3 * i + 2]}] = static_cast<int>(i);
    for (std::size_t i = 0; i < lv.size(); ++i) {
      for (int k = 0; k < 27; ++k) {
        const int dx = k / 9 - 1, dy = (k / 3) % 3 - 1, dz = k % 3 - 1;
        const auto it = index.find({lv.batch_id[i], lv.xyz[3 * i] + dx, lv.xyz[3 * i + 1] + dy, lv.xyz[3 * i + 2] + dz});
        const int expected = it == index.end() ? -1 : it->second;
        ASSERT_EQ(lv.neighbours[27 * i + k], expected) << "depth " << d << " octant " << i << " slot " << k;
      }
    }
    // children of depth d-1 seen from the parent
    const auto& up = octree.getLevel(d - 1);
    for (std::size_t p = 0; p < up.size(); ++p)
      for (int c = 0; c < 8; ++c) {
        const auto it = index.find({up.batch_id[p], 2 * up.xyz[3 * p] + ((c >> 2) & 1),
                                    2 * up.xyz[3 * p + 1] + ((c >> 1) & 1), 2 * up.xyz[3 * p + 2] + (c & 1)});
        ASSERT_EQ(up.children[8 * p + c], it == index.end() ? -1 : it->second);
      }
  }
}

TEST(Octree, KeysAreSortedBatchMajorWithXMostSignificant) {
  PointMatrix p(2, 3);
  p << -0.99f, -0.99f, 0.5f,  // x=0 y=0 z=high
      0.5f, -0.99f, -0.99f;   // x high
  Octree octree(2);
  octree.build({p});
  const auto& lv = octree.getLevel(2);
  ASSERT_EQ(lv.size(), 2u);
  // z bit is the least significant: (0,0,3) -> 0b001001 = 9; x bit most: (3,0,0) -> 0b100100 = 36
  EXPECT_EQ(lv.keys[0], 9u);
  EXPECT_EQ(lv.keys[1], 36u);
}

TEST(Octree, PlusOneWrapsToOctantZeroAndKeepsItsAverage) {
  PointMatrix p(1, 3);
  p << 1.0f, 0.3f, -0.2f;
  Octree octree(7);
  octree.build({p});
  const auto& leaf = octree.getLevel(7);
  ASSERT_EQ(leaf.size(), 1u);
  EXPECT_EQ(leaf.xyz[0], 0);  // wrapped
  EXPECT_FLOAT_EQ(octree.getInputFeatureP()[0], 1.0f);  // average keeps x = 128 -> +1
  EXPECT_NEAR(octree.getInputFeatureP()[1], 0.3f, 1e-6);
}

TEST(Octree, SinglePointAndIdenticalPointsGiveOneLeaf) {
  PointMatrix p = PointMatrix::Constant(50, 3, 0.25f);
  Octree octree(7);
  octree.build({p});
  EXPECT_EQ(octree.getLevel(7).size(), 1u);
  EXPECT_EQ(octree.getLevel(1).size(), 8u);  // dense below full depth
  EXPECT_EQ(octree.getLevel(2).size(), 1u);
  EXPECT_NEAR(octree.getInputFeatureP()[2], 0.25f, 1e-6);
}

TEST(Octree, MinusOneIsOctantZero) {
  PointMatrix p(1, 3);
  p << -1.f, -1.f, -1.f;
  Octree octree(5);
  octree.build({p});
  EXPECT_EQ(octree.getLevel(5).keys[0], 0u);
}

TEST(Octree, RejectsBadInput) {
  EXPECT_THROW(Octree(1), pcl_hfl::InvalidInputError);
  EXPECT_THROW(Octree(17), pcl_hfl::InvalidInputError);
  Octree octree(5);
  EXPECT_THROW(octree.build({}), pcl_hfl::InvalidInputError);
  EXPECT_THROW(octree.build({PointMatrix(0, 3)}), pcl_hfl::InvalidInputError);
  PointMatrix outside(1, 3);
  outside << 1.5f, 0.f, 0.f;
  EXPECT_THROW(octree.build({outside}), pcl_hfl::InvalidInputError);
  PointMatrix nan(1, 3);
  nan << std::nanf(""), 0.f, 0.f;
  EXPECT_THROW(octree.build({nan}), pcl_hfl::InvalidInputError);
  EXPECT_THROW(octree.getLevel(6), pcl_hfl::InvalidInputError);
}

TEST(Octree, DeepTreeUsesFullKeyWidth) {
  PointMatrix p(2, 3);
  p << 0.9999f, -0.9999f, 0.5f, -0.5f, 0.25f, 0.9999f;
  Octree octree(16);
  octree.build({p, p});
  const auto& leaf = octree.getLevel(16);
  ASSERT_EQ(leaf.size(), 4u);
  EXPECT_EQ(leaf.keys[2] >> 48, 1u);
  EXPECT_EQ(leaf.xyz[0], static_cast<int>((-0.5f + 1.f) * 32768.f));
}

TEST(WindowPartition, PadsToBlocksAndAssignsWindows) {
  Octree octree(6);
  octree.build({randomCloud(700, 3), randomCloud(300, 4)});
  const auto& lv = octree.getLevel(4);
  const auto wp = pcl_hfl::computeWindowPartition(octree, 4, 8, 4);
  EXPECT_EQ(wp.num_padded % 32, 0);
  EXPECT_GE(wp.num_padded, static_cast<std::int64_t>(lv.size()));
  EXPECT_LT(wp.num_padded - static_cast<std::int64_t>(lv.size()), 32);
  int total = 0;
  for (int c : wp.batch_num_windows) total += c;
  EXPECT_EQ(total, wp.num_windows);
  for (std::int64_t w = 0; w < wp.num_windows; ++w) {
    const std::int64_t first = w * 8;
    const int expected = first < static_cast<std::int64_t>(lv.size()) ? lv.batch_id[static_cast<std::size_t>(first)] : 2;
    EXPECT_EQ(wp.rt_batch_idx[static_cast<std::size_t>(w)], expected);
  }
  EXPECT_THROW(pcl_hfl::computeWindowPartition(octree, 4, 0, 4), pcl_hfl::InvalidInputError);
}

}  // namespace
