// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the parity suites of both executors share: a fixture's model config, the octree of a golden batch, and the
// comparison of a forward's intermediates ("taps") with the golden tensors of the official code.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl_hfl/model/model_config.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/threading.h>

#include "fixture_support.h"
#include "model/inference_network.h"

namespace pcl_hfl_test {

const std::string kParityFixtures = "fixtures/hotformerloc";

struct ParityFixture {
  std::string dir;
  pcl_hfl::ModelConfig cfg;
  std::vector<std::string> batches;
};

inline ParityFixture loadParityFixture(const std::string& name) {
  const Fixture f = loadFixture(name);
  ParityFixture fx;
  fx.dir = f.dir;
  fx.cfg = pcl_hfl::ModelConfig::fromFile(fx.dir + "/model.cfg");
  fx.cfg.octree_depth = f.octree_depth;
  fx.cfg.normalize_points = f.normalize_points;
  fx.cfg.validate();
  EXPECT_EQ(fx.cfg.coordinates, f.coordinates);
  for (const auto& b : f.batches) fx.batches.push_back(b.first);
  return fx;
}

/** A suite over the fixtures by name: skipped without ../shared, every thread of the machine. */
class ParityTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    PCL_HFL_REQUIRE_SHARED(kParityFixtures + "/" + GetParam() + "/weights.pth");
    pcl_hfl::setNumThreads(0);
  }
};

/** The octree of a golden batch's prepared clouds. */
inline pcl_hfl::Octree goldenOctree(const std::map<std::string, Golden>& golden, int depth) {
  std::vector<pcl_hfl::PointMatrix> clouds;
  for (int j = 0; golden.count("prepared_cloud" + std::to_string(j)); ++j) {
    const Golden& g = golden.at("prepared_cloud" + std::to_string(j));
    pcl_hfl::PointMatrix m(g.size(0), 3);
    std::copy(g.values.begin(), g.values.end(), m.data());
    clouds.push_back(std::move(m));
  }
  pcl_hfl::Octree octree(depth);
  octree.build(clouds);
  return octree;
}

/** Max abs difference relative to the golden tensor's scale (at least 1). Relay-token tensors of the official code
 *  also hold pure-padding windows, which neither executor computes: compare the rows both have. */
inline double relativeError(const pcl_hfl::model::Tap& mine, const Golden& golden) {
  const bool fewer_rows = mine.shape.size() == 2 && golden.shape.size() == 2 && mine.shape[0] < golden.shape[0] &&
                          mine.shape[1] == golden.shape[1];
  EXPECT_TRUE(fewer_rows || mine.shape == golden.shape);
  if (!fewer_rows && mine.shape != golden.shape) return INFINITY;
  double scale = 1.0, worst = 0.0;
  for (std::size_t i = 0; i < mine.values.size(); ++i) scale = std::max(scale, std::abs(golden.values[i]));
  for (std::size_t i = 0; i < mine.values.size(); ++i) worst = std::max(worst, std::abs(mine.values[i] - golden.values[i]));
  return worst / scale;
}

/** Every tap the golden file also holds within 1e-4 of it, and at least one of every module family checked.
 *  Prints the worst under \p label. */
inline void expectTapsMatchGolden(const std::map<std::string, pcl_hfl::model::Tap>& taps,
                                  const std::map<std::string, Golden>& golden, bool adape, const std::string& label) {
  int compared = 0;
  double worst = 0;
  std::string worst_name;
  for (const auto& [name, tap] : taps) {
    if (name == "descriptor" || !golden.count(name)) continue;
    const double err = relativeError(tap, golden.at(name));
    EXPECT_LT(err, 1e-4) << name;
    if (err > worst) worst = err, worst_name = name;
    ++compared;
  }
  // Every module family must have been checked, not just whatever happened to share a name.
  for (const char* key : {"stem_out", "octf_block0_out#0", "octf_downsample_out", "pyramid_downsample0_out",
                          "relay_token_init_pre_adape_call0", "rtsa0_out[depth", "hosa_level2_block1_out#1",
                          "attpool0_out", "mixer_out"}) {
    const bool found = std::any_of(taps.begin(), taps.end(), [&](const auto& kv) {
      return kv.first.rfind(key, 0) == 0 && golden.count(kv.first);
    });
    EXPECT_TRUE(found) << key;
  }
  if (adape) EXPECT_TRUE(golden.count("adape_out_call0") && taps.count("adape_out_call0"));
  std::printf("[parity] %s: %d intermediates, worst %.3g (%s)\n", label.c_str(), compared, worst, worst_name.c_str());
}

}  // namespace pcl_hfl_test
