// End to end from the raw fixture PCDs: the PCL classes and pcl_hfl_describe give the official descriptors.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/features/model_loading.h>
#include <pcl_hfl/features/octree_attention_estimation.h>
#include <pcl_hfl/threading.h>

#include "fixture_support.h"

using namespace pcl_hfl_test;

namespace {

pcl_hfl::LoadedModel fixtureModel(const Fixture& fx) {
  pcl_hfl::ModelSource src;
  src.config_path = fx.dir + "/model.cfg";
  src.weights_path = fx.dir + "/weights.pth";
  src.octree_depth = fx.octree_depth;
  src.normalize_points = fx.normalize_points;
  src.coordinates = fx.coordinates;
  return pcl_hfl::loadModel(src);
}

pcl::PointCloud<pcl::PointXYZ>::Ptr loadCloud(const std::string& path) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  EXPECT_EQ(pcl::io::loadPCDFile(path, *cloud), 0) << path;
  return cloud;
}

double maxAbsRowDiff(const float* ours, const at::Tensor& ref_row) {
  double m = 0;
  const at::Tensor r = ref_row.contiguous();
  for (int i = 0; i < r.numel(); ++i) m = std::max(m, std::abs(double(ours[i]) - double(r.data_ptr<float>()[i])));
  return m;
}

class FeatureParity : public ::testing::TestWithParam<std::string> {};

TEST_P(FeatureParity, GlobalDescriptorFromRawCloudMatchesOfficial) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/" + GetParam());
  pcl_hfl::setNumThreads(2);
  const Fixture fx = loadFixture(GetParam());
  const auto loaded = fixtureModel(fx);
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
  est.setModel(loaded.model);
  for (const auto& [batch_name, members] : fx.batches) {
    SCOPED_TRACE(batch_name);
    const auto golden = loadGolden(fx.dir + "/golden_" + batch_name + ".pt");
    const at::Tensor ref = golden.at("descriptor");
    std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds;
    for (int m : members) clouds.push_back(loadCloud(fx.dir + "/" + fx.clouds[static_cast<std::size_t>(m)]));
    // the whole batch as the official evaluation ran it
    pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> batch_out;
    est.computeBatch(clouds, batch_out, static_cast<int>(clouds.size()));
    ASSERT_EQ(batch_out.size(), clouds.size());
    for (std::size_t j = 0; j < clouds.size(); ++j)
      EXPECT_LE(maxAbsRowDiff(batch_out[j].descriptor, ref[static_cast<long>(j)]), 1e-5) << "cloud " << j;
    // the first cloud of a batch equals its single-cloud descriptor (spec §3.11)
    est.setInputCloud(clouds[0]);
    pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> single;
    est.compute(single);
    ASSERT_EQ(single.size(), 1u);
    EXPECT_LE(maxAbsRowDiff(single[0].descriptor, ref[0]), 1e-5);
  }
}

TEST_P(FeatureParity, LocalFeaturesMatchOfficialAndCentresSitOnThePoints) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/" + GetParam());
  const Fixture fx = loadFixture(GetParam());
  const auto loaded = fixtureModel(fx);
  const auto golden = loadGolden(fx.dir + "/golden_b1.pt");
  const auto cloud = loadCloud(fx.dir + "/" + fx.clouds[static_cast<std::size_t>(fx.batches.at("b1")[0])]);
  pcl_hfl::OctreeAttentionEstimation<pcl::PointXYZ> est;
  est.setModel(loaded.model);
  est.setInputCloud(cloud);
  std::vector<pcl_hfl::OctreeLocalFeatures> levels;
  est.compute(levels);
  ASSERT_EQ(levels.size(), 3u);
  const int last_block = loaded.model->getConfig().num_blocks.back() - 1;
  for (std::size_t j = 0; j < levels.size(); ++j) {
    const at::Tensor ref =
        golden.at("hosa_level" + std::to_string(j) + "_block" + std::to_string(last_block) + "_out#0");
    ASSERT_EQ(static_cast<long>(levels[j].centres.size()), ref.size(0));
    ASSERT_EQ(levels[j].channels, ref.size(1));
    const at::Tensor ours = torch::from_blob(levels[j].features.data(), {ref.size(0), ref.size(1)}, at::kFloat);
    EXPECT_LE(maxAbsDiff(ours, ref), 1e-4 * (1.0 + ref.abs().max().item<double>())) << "level " << j;
  }
  if (fx.coordinates != "cartesian") return;  // cylindrical octants are not boxes in the input frame
  // Every octant holds input points, so its centre lies within half an octant diagonal of some point, except the
  // octants of index 0 on an axis: points at +1.0 wrap there (ocnn's behaviour, spec §2.4).
  Eigen::Vector3f lo(1e30f, 1e30f, 1e30f), hi = -lo;
  for (const auto& p : *cloud) {
    lo = lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
  }
  const float extent = fx.normalize_points ? (hi - lo).maxCoeff() : 2.0f;
  const auto& finest = levels[0];
  const float half_diag = 0.5f * std::sqrt(3.0f) * extent / static_cast<float>(1 << finest.depth);
  const Eigen::Vector3f box_centre = 0.5f * (lo + hi);
  const float cell = extent / static_cast<float>(1 << finest.depth);
  int checked = 0;
  for (std::size_t i = 0; i < finest.centres.size(); i += 7) {
    const Eigen::Vector3f origin = fx.normalize_points ? Eigen::Vector3f(box_centre.array() - 0.5f * extent)
                                                       : Eigen::Vector3f::Constant(-1.0f);
    const Eigen::Vector3f rel = finest.centres[i].getVector3fMap() - origin;
    if ((rel / cell).minCoeff() < 1.0f) continue;
    ++checked;
    float best = 1e30f;
    for (const auto& p : *cloud) best = std::min(best, (p.getVector3fMap() - finest.centres[i].getVector3fMap()).norm());
    ASSERT_LE(best, half_diag * 1.001f) << "centre " << i;
  }
  EXPECT_GT(checked, 10);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, FeatureParity, ::testing::ValuesIn(fixtureNames()), [](const auto& info) {
  std::string n = info.param;
  for (char& c : n)
    if (c == '-') c = '_';
  return n;
});

TEST(GlobalDescriptorEstimation, MisuseGivesEmptyOutputAndBatchErrorsNameTheCloud) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-cswp");
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> out;
  est.compute(out);  // no model
  EXPECT_TRUE(out.empty());
  const auto loaded = fixtureModel(loadFixture("tiny-cswp"));
  est.setModel(loaded.model);
  pcl::PointCloud<pcl::PointXYZ>::Ptr nan_cloud(new pcl::PointCloud<pcl::PointXYZ>);
  nan_cloud->push_back(pcl::PointXYZ(std::nanf(""), 0, 0));
  est.setInputCloud(nan_cloud);
  est.compute(out);  // nothing finite
  EXPECT_TRUE(out.empty());
  std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> batch{nan_cloud};
  try {
    est.computeBatch(batch, out);
    FAIL() << "expected an error";
  } catch (const pcl_hfl::InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("cloud 0"), std::string::npos);
  }
}

// ---- the tool ----

TEST(DescribeTool, TextOutputMatchesOfficialDescriptorsWithBatching) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-cswp");
  const Fixture fx = loadFixture("tiny-cswp");
  const auto golden = loadGolden(fx.dir + "/golden_b3.pt");
  const std::string out = ::testing::TempDir() + "/describe_b3.txt";
  std::string cmd = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_describe --quiet --model-config " + fx.dir +
                    "/model.cfg --weights " + fx.dir + "/weights.ckpt --octree-depth 7 --normalize --batch-size 3 "
                    "--threads 2 --format text";
  for (int m : fx.batches.at("b3")) cmd += " " + fx.dir + "/" + fx.clouds[static_cast<std::size_t>(m)];
  cmd += " " + out + " 2>&1";
  int status = 0;
  const std::string log = runCommand(cmd, &status);
  ASSERT_EQ(status, 0) << log;
  EXPECT_NE(log.find("3 done, 0 skipped, 0 failed"), std::string::npos) << log;
  std::ifstream in(out);
  std::string line;
  int row = 0;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string name;
    ss >> name;
    EXPECT_EQ(name, fx.dir + "/" + fx.clouds[static_cast<std::size_t>(fx.batches.at("b3")[static_cast<std::size_t>(row)])]);
    std::vector<float> values;
    float v;
    while (ss >> v) values.push_back(v);
    ASSERT_EQ(values.size(), 256u);
    EXPECT_LE(maxAbsRowDiff(values.data(), golden.at("descriptor")[row]), 1e-5) << "row " << row;
    ++row;
  }
  EXPECT_EQ(row, 3);
}

TEST(DescribeTool, UsageErrorsExitTwoAndLeaveNoOutput) {
  const std::string tool = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_describe";
  const std::string out = ::testing::TempDir() + "/never.desc";
  std::remove(out.c_str());
  int status = 0;
  runCommand(tool + " --bogus-flag x.pcd " + out + " 2>&1", &status);
  EXPECT_EQ(status, 2);
  runCommand(tool + " x.pcd " + out + " 2>&1", &status);  // no weights
  EXPECT_EQ(status, 2);
  const std::string help = runCommand(tool + " --help", &status);
  EXPECT_EQ(status, 0);
  EXPECT_NE(help.find("Example"), std::string::npos);
  runCommand(tool + " --random-weights /nonexistent.pcd " + out + " 2>&1", &status);
  EXPECT_EQ(status, 1);
  EXPECT_FALSE(pathExists(out));
}

}  // namespace
