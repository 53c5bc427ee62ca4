// SPDX-License-Identifier: BSD-3-Clause
// The shipped default model (models/default.cfg + default.pth) through the tools, as a user without model flags
// gets it: its preprocessing recorded, turned clouds described alike, and on the real HKU loop (../shared/data) the
// bar the model card promises: above Scan Context (AR@1 0.60, AR@5 0.88) as recorded and with turned queries.
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl_hfl/io/descriptor_file.h>

#include "io/csv.h"
#include "synthetic_scenes.h"
#include "test_support.h"

namespace {

const std::string kBin = PCL_HFL_BINARY_DIR;
const std::string kSource = PCL_HFL_SOURCE_DIR;

std::string quote(const std::string& s) { return "'" + s + "'"; }

// The tools without model flags; the variable must not point elsewhere.
std::string defaultModelRun(const std::string& cmd) { return "env -u PCL_HFL_DEFAULT_MODEL -u PCL_HFL_MODELS_DIR " + cmd; }

TEST(DefaultModel, IsShippedAndDescribesTurnedCloudsAlike) {
  ASSERT_TRUE(pcl_hfl_test::pathExists(kSource + "/models/default.pth")) << "the default model is not in models/";
  if (!pcl_hfl_test::pathExists(kBin + "/pcl_hfl_describe")) GTEST_SKIP() << "pcl_hfl_describe is not built";
  pcl_hfl_test::TempDir tmp;
  const std::string cloud = tmp / "scene.pcd";
  pcl_hfl_test::writeScenePcd(cloud, 5, 3000);
  int rc = -1;
  const std::string plain = tmp / "plain.desc", turned = tmp / "turned.desc";
  std::string out = pcl_hfl_test::runCommand(
      defaultModelRun(kBin + "/pcl_hfl_describe -q --threads 1 " + quote(cloud) + " " + quote(plain) + " 2>&1"), &rc);
  ASSERT_EQ(rc, 0) << out;
  out = pcl_hfl_test::runCommand(defaultModelRun(kBin + "/pcl_hfl_describe -q --threads 1 --yaw-seed 3 " + quote(cloud) +
                                                 " " + quote(turned) + " 2>&1"),
                                 &rc);
  ASSERT_EQ(rc, 0) << out;
  const auto a = pcl_hfl::io::readDescriptorFile(plain), b = pcl_hfl::io::readDescriptorFile(turned);
  EXPECT_EQ(a.model.preset, "default");
  EXPECT_NE(a.model.preprocessing.find(";crop=30"), std::string::npos) << a.model.preprocessing;
  EXPECT_NE(a.model.preprocessing.find(";yaw=centroid"), std::string::npos) << a.model.preprocessing;
  ASSERT_EQ(a.size(), 1u);
  double dot = 0, norm = 0;
  for (std::size_t k = 0; k < a.descriptor_size; ++k) dot += double(a.row(0)[k]) * b.row(0)[k], norm += double(a.row(0)[k]) * a.row(0)[k];
  EXPECT_NEAR(norm, 1.0, 1e-5);
  EXPECT_GT(dot, 0.9999);
}

TEST(DefaultModel, BeatsScanContextOnTheRealHkuLoop) {
  PCL_HFL_REQUIRE_SHARED("data/hku_livox_loop1");
  if (!pcl_hfl_test::pathExists(kBin + "/pcl_hfl_eval")) GTEST_SKIP() << "the tools are not built";
  int rc = -1;
  const std::string out = pcl_hfl_test::runCommand(
      defaultModelRun(kSource + "/share/scripts/eval_real_sequences.sh --bin " + quote(kBin) +
                      " --only hku -- --threads 2 2>&1"),
      &rc);
  ASSERT_EQ(rc, 0) << out;
  // Rows: label AR@1 AR@5 AR@1% MRR n (models/README.md: the protocol and the figures).
  std::istringstream in(out);
  double recorded_ar1 = -1, turned_ar1 = -1;
  for (std::string line; std::getline(in, line);) {
    std::istringstream row(line);
    std::string label;
    double ar1 = 0, ar5 = 0, ar1pc = 0, mrr = 0;
    int n = 0;
    if (!(row >> label >> ar1 >> ar5 >> ar1pc >> mrr >> n) || (label != "hku" && label != "hku_rotated")) continue;
    SCOPED_TRACE(line);
    EXPECT_EQ(n, 52);
    EXPECT_GT(ar1, 60.0);  // Scan Context: recall@1 0.60, recall@5 0.88 (the default-model issue)
    EXPECT_GT(ar5, 88.0);
    (label == "hku" ? recorded_ar1 : turned_ar1) = ar1;
  }
  ASSERT_GE(recorded_ar1, 0) << out;
  ASSERT_GE(turned_ar1, 0) << out;
  EXPECT_NEAR(turned_ar1, recorded_ar1, 4.0);  // yaw alignment: a turned query scores as recorded (one query: 1.9)
}

TEST(DefaultModel, DemoRunsTheWholeJob) {
  // The README's first command, on the tools already built: world, submaps, descriptors, index, query, scores and
  // pictures, with the default model (no random-weights banner).
  if (!pcl_hfl_test::pathExists(kBin + "/pcl_hfl_simulate")) GTEST_SKIP() << "the tools are not built";
  pcl_hfl_test::TempDir tmp;
  int rc = -1;
  const std::string out = pcl_hfl_test::runCommand(
      defaultModelRun("PCL_HFL_DEMO_SKIP_BUILD=1 PCL_HFL_BIN=" + quote(kBin) + " DEMO_OUT=" + quote(tmp.path()) +
                      " THREADS=2 " + quote(kSource + "/scripts/demo.sh") + " 2>&1"),
      &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(out.find("RANDOM WEIGHTS"), std::string::npos) << out;
  EXPECT_NE(out.find("the default model"), std::string::npos) << out;
  for (const char* f : {"recall.csv", "recall.png", "map.png", "map.hfli", "recall_random_weights.csv"})
    EXPECT_TRUE(pcl_hfl_test::pathExists(tmp / f)) << f;
  // One pair scored (the second run's scans against the first run's), every query evaluated; the trained model
  // well above the same network with random weights (models/README.md, the demo: 71.1 against 13.2).
  auto scoredPair = [&](const std::string& csv_name) {
    int pairs = 0, queries = -1, evaluated = -2;
    double ar1 = -1;
    pcl_hfl::io::forEachCsvRow(tmp / csv_name, [&](const std::vector<std::string>& f, const std::string& where) {
      if (f.front() != "pair") return;
      ++pairs;
      ASSERT_GE(f.size(), 7u) << where;
      queries = std::stoi(f[4]), evaluated = std::stoi(f[5]), ar1 = std::stod(f[6]);
    });
    EXPECT_EQ(pairs, 1) << csv_name;
    EXPECT_GT(queries, 50) << csv_name;
    EXPECT_EQ(evaluated, queries) << csv_name;
    return ar1;
  };
  EXPECT_GT(scoredPair("recall.csv"), scoredPair("recall_random_weights.csv") + 20.0) << out;
}

}  // namespace
