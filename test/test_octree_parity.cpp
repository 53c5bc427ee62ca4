// SPDX-License-Identifier: BSD-3-Clause
// The octree, from the raw fixture PCDs, reproduces the official ocnn/HOTFormerLoc structures exactly
// (keys, counts, the P feature, window statistics, relay-token batch assignment).
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/octree/window_partition.h>

#include "fixture_support.h"

using namespace pcl_hfl_test;

namespace {

int patchSizeOf(const Fixture& f) {
  std::ifstream in(f.dir + "/model.cfg");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("patch_size=", 0) == 0) return std::stoi(line.substr(11));
  return 0;
}

class OctreeParity : public ::testing::TestWithParam<std::string> {};

TEST_P(OctreeParity, MatchesOfficialStructuresFromRawPcd) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/" + GetParam());
  const Fixture fx = loadFixture(GetParam());
  const int K = patchSizeOf(fx);
  ASSERT_GT(K, 0);
  pcl_hfl::PreprocessingOptions opts;
  opts.normalize = fx.normalize_points;
  opts.coordinates = pcl_hfl::parseCoordinateSystem(fx.coordinates);

  for (const auto& [batch_name, members] : fx.batches) {
    SCOPED_TRACE(fx.name + "/" + batch_name);
    const auto golden = loadGolden(fx.dir + "/golden_" + batch_name + ".pt");
    std::vector<pcl_hfl::PointMatrix> prepared;
    for (std::size_t j = 0; j < members.size(); ++j) {
      const auto loaded = pcl_hfl::io::loadPointsPCD(fx.dir + "/" + fx.clouds[static_cast<std::size_t>(members[j])]);
      prepared.push_back(pcl_hfl::preparePoints(loaded.points, opts));
      const Golden& ref = golden.at("prepared_cloud" + std::to_string(j));
      ASSERT_EQ(ref.size(0), prepared.back().rows()) << "cloud " << j;
      EXPECT_LE(maxAbsDiff(prepared.back().data(), ref.values.data(), ref.values.size()), 1e-6) << "prepared cloud " << j;
    }

    pcl_hfl::Octree octree(fx.octree_depth);
    octree.build(prepared);
    for (int d = 0; d <= fx.octree_depth; ++d) {
      const std::string key_name = "keys_nonempty_depth" + std::to_string(d);
      if (!golden.count(key_name)) continue;
      const auto& lv = octree.getLevel(d);
      const auto ref_keys = golden.at(key_name).as<std::int64_t>();
      ASSERT_EQ(ref_keys.size(), lv.keys.size()) << key_name;
      for (std::size_t i = 0; i < ref_keys.size(); ++i)
        ASSERT_EQ(static_cast<std::uint64_t>(ref_keys[i]), lv.keys[i]) << key_name << " row " << i;
      EXPECT_EQ(golden.at("batch_nnum_nempty_depth" + std::to_string(d)).as<std::int32_t>(), lv.batch_count)
          << d;
    }

    const auto& feat = octree.getInputFeatureP();
    const Golden& ref_p = golden.at("input_feature_P");
    ASSERT_EQ(static_cast<std::size_t>(ref_p.numel()), feat.size());
    EXPECT_LE(maxAbsDiff(feat.data(), ref_p.values.data(), feat.size()), 1e-6);

    int checked_depths = 0;
    for (int d = 0; d <= fx.octree_depth; ++d) {
      if (!golden.count("rt_batch_idx_depth" + std::to_string(d))) continue;
      ++checked_depths;
      const auto wp = pcl_hfl::computeWindowPartition(octree, d, K, 4);
      const std::string stats_name = "window_stats_depth" + std::to_string(d);
      if (golden.count(stats_name)) {  // absent where ADaPE is off (Wild-Places)
        const Golden& ref_stats = golden.at(stats_name);
        ASSERT_EQ(ref_stats.size(0), wp.num_windows) << stats_name;
        EXPECT_LE(maxAbsDiff(wp.window_stats.data(), ref_stats.values.data(), ref_stats.values.size()), 1e-6)
            << stats_name;
      }
      EXPECT_EQ(golden.at("rt_batch_idx_depth" + std::to_string(d)).as<std::int64_t>(), wp.rt_batch_idx) << d;
      EXPECT_EQ(golden.at("batch_num_windows_depth" + std::to_string(d)).as<std::int32_t>(),
                wp.batch_num_windows)
          << d;
    }
    EXPECT_EQ(checked_depths, 3) << "expected window data for the three pyramid depths";
  }
}

INSTANTIATE_TEST_SUITE_P(Fixtures, OctreeParity, ::testing::ValuesIn(fixtureNames()),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

}  // namespace
