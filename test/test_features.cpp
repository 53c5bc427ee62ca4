// SPDX-License-Identifier: BSD-3-Clause
// End to end from the raw fixture PCDs: the PCL classes and pcl_hfl_describe give the official descriptors.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/attention_windows.h>
#include <pcl_hfl/features/describe_job.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/model/model_loading.h>
#include <pcl_hfl/features/octree_attention_estimation.h>
#include <pcl_hfl/threading.h>

#include "fixture_support.h"
#include "model/network_structure.h"
#include "model/state_dict.h"
#include "png_probe.h"
#include "synthetic_scenes.h"

#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/octree/octree.h>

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

double maxAbsRowDiff(const float* ours, const std::vector<double>& ref_row) {
  return maxAbsDiff(ours, ref_row.data(), ref_row.size());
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
    const Golden& ref = golden.at("descriptor");
    std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> clouds;
    for (int m : members) clouds.push_back(loadCloud(fx.dir + "/" + fx.clouds[static_cast<std::size_t>(m)]));
    // the whole batch as the official evaluation ran it
    pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> batch_out;
    est.computeBatch(clouds, batch_out, static_cast<int>(clouds.size()));
    ASSERT_EQ(batch_out.size(), clouds.size());
    for (std::size_t j = 0; j < clouds.size(); ++j)
      EXPECT_LE(maxAbsRowDiff(batch_out[j].descriptor, ref.row(static_cast<long>(j))), 1e-5) << "cloud " << j;
    // the first cloud of a batch equals its single-cloud descriptor (spec §3.11)
    est.setInputCloud(clouds[0]);
    pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> single;
    est.compute(single);
    ASSERT_EQ(single.size(), 1u);
    EXPECT_LE(maxAbsRowDiff(single[0].descriptor, ref.row(0)), 1e-5);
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
  est.computeLevels(levels);
  ASSERT_EQ(levels.size(), 3u);
  const int last_block = loaded.model->getConfig().num_blocks.back() - 1;
  for (std::size_t j = 0; j < levels.size(); ++j) {
    const Golden& ref =
        golden.at("hosa_level" + std::to_string(j) + "_block" + std::to_string(last_block) + "_out#0");
    ASSERT_EQ(static_cast<long>(levels[j].centres.size()), ref.size(0));
    ASSERT_EQ(levels[j].channels, ref.size(1));
    double scale = 0;
    for (double v : ref.values) scale = std::max(scale, std::abs(v));
    EXPECT_LE(maxAbsDiff(levels[j].features.data(), ref.values.data(), ref.values.size()), 1e-4 * (1.0 + scale))
        << "level " << j;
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

TEST(GlobalDescriptorEstimation, ChecksIndicesAndCopiesTheHeader) {
  // As pcl::VFHEstimation: initCompute() refuses indices outside the cloud (they used to be read out of bounds),
  // the output carries the input's header and is dense.
  const auto model = std::make_shared<pcl_hfl::HotFormerLoc>(pcl_hfl::ModelConfig::fromFile(
      std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg"));
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
  est.setModel(model);
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 500; ++i) cloud->push_back(pcl::PointXYZ(0.01f * i, 0.002f * i * (i % 3), 0.1f * (i % 5)));
  cloud->header.frame_id = "lidar";
  cloud->header.stamp = 1234;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> out;
  est.compute(out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.header.frame_id, "lidar");
  EXPECT_EQ(out.header.stamp, 1234u);
  EXPECT_TRUE(out.is_dense);
  auto bad = std::make_shared<pcl::Indices>(pcl::Indices{0, 1, 2, 100000});
  est.setIndices(bad);
  est.compute(out);
  EXPECT_TRUE(out.empty());
  auto good = std::make_shared<pcl::Indices>(pcl::Indices{0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
  est.setIndices(good);
  est.compute(out);
  EXPECT_EQ(out.size(), 1u);
}

TEST(GlobalDescriptorEstimation, SetModelUsesTheConfigsCrop) {
  // A config with crop_radius describes cropped clouds through the PCL class, as the tools do (setModel used to
  // ignore the crop).
  pcl_hfl::ModelConfig cfg = pcl_hfl::ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  cfg.normalize_points = true;
  cfg.crop_radius = 5.0;
  const auto model = std::make_shared<pcl_hfl::HotFormerLoc>(cfg, 7);
  pcl::PointCloud<pcl::PointXYZ>::Ptr near_only(new pcl::PointCloud<pcl::PointXYZ>), with_far(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 800; ++i) {
    const pcl::PointXYZ p(4.0f * std::cos(0.37f * i) * (i % 7) / 7.0f, 4.0f * std::sin(0.37f * i) * (i % 5) / 5.0f,
                          0.2f * (i % 9));
    near_only->push_back(p);
    with_far->push_back(p);
  }
  for (int i = 0; i < 200; ++i) with_far->push_back(pcl::PointXYZ(30.0f + 0.1f * i, -20.0f, 3.0f));
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
  est.setModel(model);
  EXPECT_EQ(est.getPreprocessing().crop_radius, 5.0);
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> a, b;
  est.setInputCloud(near_only);
  est.compute(a);
  est.setInputCloud(with_far);
  est.compute(b);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  // The far points lie outside the crop: both clouds give the same descriptor.
  for (int i = 0; i < 256; ++i) EXPECT_EQ(a[0].descriptor[i], b[0].descriptor[i]) << i;
  // And the same as the tools' pipeline (loadModel with the config's crop).
  pcl_hfl::DescriptorPipeline pipeline(model);
  const auto d = pipeline.describeBatch({pipeline.prepare(pcl_hfl::toPointMatrix(*with_far))});
  for (int i = 0; i < 256; ++i) EXPECT_EQ(d[static_cast<std::size_t>(i)], b[0].descriptor[i]) << i;
}

TEST(OctreeAttentionEstimation, LocalFeaturesAsAPclCloudWriteToPcd) {
  // A 256-wide pyramid (the released structure, random weights): compute() gives one registered point per octant
  // of every level, finest first, equal to computeLevels(), and the cloud round-trips through a PCD file.
  const auto model = std::make_shared<pcl_hfl::HotFormerLoc>(pcl_hfl::ModelConfig::preset("cs-wild-places"), 5);
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 3000; ++i)
    cloud->push_back(pcl::PointXYZ(10.0f * std::cos(0.1f * i), 10.0f * std::sin(0.13f * i), 0.01f * (i % 300)));
  cloud->header.frame_id = "base";
  pcl_hfl::OctreeAttentionEstimation<pcl::PointXYZ> est;
  est.setModel(model);
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_hfl::OctreeLocalFeature256> features;
  est.compute(features);
  std::vector<pcl_hfl::OctreeLocalFeatures> levels;
  est.computeLevels(levels);
  ASSERT_EQ(levels.size(), 3u);
  std::size_t total = 0;
  for (const auto& l : levels) total += l.centres.size();
  ASSERT_EQ(features.size(), total);
  EXPECT_EQ(features.header.frame_id, "base");
  EXPECT_EQ(features[0].depth, levels[0].depth);
  EXPECT_EQ(features.back().depth, levels.back().depth);
  const auto& last = levels.back();
  const std::size_t i = last.centres.size() - 1;
  EXPECT_EQ(features.back().x, last.centres[i].x);
  for (int c = 0; c < 256; ++c) ASSERT_EQ(features.back().feature[c], last.features[i * 256 + static_cast<std::size_t>(c)]);
  pcl_hfl_test::TempDir tmp;
  ASSERT_EQ(pcl::io::savePCDFileBinary(tmp / "local.pcd", features), 0);
  pcl::PointCloud<pcl_hfl::OctreeLocalFeature256> back;
  ASSERT_EQ(pcl::io::loadPCDFile(tmp / "local.pcd", back), 0);
  ASSERT_EQ(back.size(), features.size());
  EXPECT_EQ(back[7].depth, features[7].depth);
  EXPECT_EQ(back[7].feature[100], features[7].feature[100]);
  // A pyramid of another width refuses the 256-channel type (computeLevels serves it).
  est.setModel(std::make_shared<pcl_hfl::HotFormerLoc>(
      pcl_hfl::ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg")));
  est.compute(features);
  EXPECT_TRUE(features.empty());
}

TEST(AttentionWindows, EveryOctantOfADepthInItsWindowAndPictures) {
  // Windows are K consecutive octants: at every attention depth the points' windows cover 0..ceil(N_d/K)-1 (every
  // octant holds a point), dilated windows permute within blocks of K * dilation, and points stay in the input frame.
  const pcl_hfl::ModelConfig cfg =
      pcl_hfl::ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  const auto model = std::make_shared<pcl_hfl::HotFormerLoc>(cfg, 3);
  pcl_hfl::DescriptorPipeline pipeline(model);
  pcl_hfl::PointMatrix raw(5000, 3);
  for (int i = 0; i < 5000; ++i) raw.row(i) << 20.0f * std::cos(0.01f * i), 15.0f * std::sin(0.013f * i), 0.002f * i;
  const pcl_hfl::AttentionWindows w = pcl_hfl::attentionWindows(pipeline, raw);
  ASSERT_EQ(w.levels.size(), 2u + static_cast<std::size_t>(cfg.num_pyramid_levels));
  EXPECT_EQ(w.levels[0].depth, cfg.getStageDepth());
  EXPECT_EQ(w.levels[1].dilation, cfg.dilation);
  EXPECT_EQ(w.levels[2].depth, cfg.getPyramidDepth(0));
  ASSERT_EQ(static_cast<std::size_t>(w.points.rows()), w.levels[0].window.size());
  pcl_hfl::Octree octree(cfg.octree_depth);
  octree.build({pipeline.prepare(raw)});
  for (const auto& l : w.levels) {
    const std::size_t octants = octree.getLevel(l.depth).size();
    const std::size_t windows = (octants + cfg.patch_size - 1) / cfg.patch_size;
    std::set<std::int64_t> seen(l.window.begin(), l.window.end());
    if (l.dilation == 1) {
      EXPECT_EQ(seen.size(), windows) << "depth " << l.depth;
      EXPECT_EQ(*seen.rbegin(), static_cast<std::int64_t>(windows) - 1);
    }
    EXPECT_GE(*seen.begin(), 0);
  }
  EXPECT_NEAR(w.points.col(0).maxCoeff(), 20.0f, 0.05f);  // metres again
  pcl_hfl_test::TempDir tmp;
  const auto files = pcl_hfl::writeAttentionWindows(tmp / "scan", w);
  ASSERT_EQ(files.size(), w.levels.size() + 1);
  pcl::PointCloud<pcl::PointXYZRGB> coloured;
  ASSERT_EQ(pcl::io::loadPCDFile(files[0], coloured), 0);
  EXPECT_EQ(coloured.size(), static_cast<std::size_t>(w.points.rows()));
  const auto png = pcl_hfl_test::decodePng(pcl_hfl::io::readFile(files.back()));
  EXPECT_EQ(png.width, static_cast<int>(w.levels.size()) * 430 + 10);
}

TEST(DefaultModel, FoundInTheModelsDirAndUsedWithoutSetModel) {
  // A default model: models/default.cfg naming its weights (relative to the config). Tools' and classes' model
  // when none is given; $PCL_HFL_DEFAULT_MODEL names another config.
  pcl_hfl_test::TempDir tmp;
  const pcl_hfl::ModelConfig cfg =
      pcl_hfl::ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  const pcl_hfl::HotFormerLoc seeded(cfg, 11);
  seeded.saveWeights(tmp / "w.pth");
  std::ifstream in(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  std::stringstream text;
  text << in.rdbuf() << "weights=w.pth\n";
  std::ofstream(tmp / "default.cfg") << text.str();
  setenv("PCL_HFL_MODELS_DIR", tmp.path().c_str(), 1);
  const pcl_hfl::ModelConfig found = pcl_hfl::ModelConfig::preset(pcl_hfl::kDefaultPreset);
  EXPECT_EQ(found.weights_path, tmp / "w.pth");
  const pcl_hfl::LoadedModel loaded = pcl_hfl::loadModel(pcl_hfl::ModelSource());
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 800; ++i) cloud->push_back(pcl::PointXYZ(0.05f * (i % 40), 0.07f * (i / 40), 0.3f * (i % 3)));
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> implicit, explicit_model;
  implicit.setInputCloud(cloud);
  explicit_model.setModel(loaded.model);
  explicit_model.setInputCloud(cloud);
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> a, b;
  implicit.compute(a);
  explicit_model.compute(b);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  for (int i = 0; i < 256; ++i) ASSERT_EQ(a[0].descriptor[i], b[0].descriptor[i]);
  // The environment variable wins for the default; a missing default is a clear error.
  setenv("PCL_HFL_DEFAULT_MODEL", (tmp / "missing.cfg").c_str(), 1);
  EXPECT_THROW(pcl_hfl::loadModel(pcl_hfl::ModelSource()), pcl_hfl::IOError);
  unsetenv("PCL_HFL_DEFAULT_MODEL");
  setenv("PCL_HFL_MODELS_DIR", (tmp / "empty").c_str(), 1);
  if (!pcl_hfl_test::pathExists(std::string(PCL_HFL_SOURCE_DIR) + "/models/default.cfg")) {
    try {
      pcl_hfl::loadModel(pcl_hfl::ModelSource());
      ADD_FAILURE() << "no default model, no error";
    } catch (const pcl_hfl::ModelError& e) {
      EXPECT_NE(std::string(e.what()).find("default"), std::string::npos) << e.what();
    }
  }
  unsetenv("PCL_HFL_MODELS_DIR");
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
    EXPECT_LE(maxAbsRowDiff(values.data(), golden.at("descriptor").row(row)), 1e-5) << "row " << row;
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
  // No model flags: the default model; where it is not installed, one line says what to give instead.
  const std::string missing =
      runCommand("PCL_HFL_DEFAULT_MODEL=/nonexistent/default.cfg " + tool + " x.pcd " + out + " 2>&1", &status);
  EXPECT_EQ(status, 1);
  EXPECT_NE(missing.find("/nonexistent/default.cfg"), std::string::npos) << missing;
  const std::string help = runCommand(tool + " --help", &status);
  EXPECT_EQ(status, 0);
  EXPECT_NE(help.find("Example"), std::string::npos);
  const std::string unreadable =
      runCommand(tool + " --preset cs-wild-places --random-weights /nonexistent.pcd " + out + " 2>&1", &status);
  EXPECT_EQ(status, 1);
  EXPECT_NE(unreadable.find("/nonexistent.pcd"), std::string::npos) << unreadable;
  EXPECT_FALSE(pathExists(out));
}

}  // namespace

// No descriptor file takes NaN or infinite values, nor a zero vector from a model that normalizes its descriptors:
// the pipeline refuses them where they are made (pcl_hfl_describe reports the cloud and goes on).
TEST(DescriptorPipeline, RefusesNonFiniteAndZeroDescriptors) {
  const TempDir tmp;
  const pcl_hfl::ModelConfig config =
      pcl_hfl::ModelConfig::fromString(std::string(tinyModelConfig()) + "[INFERENCE]\nnormalize_points=True\n");
  const auto structure = pcl_hfl::model::describeNetwork(config);
  for (const float fill : {std::numeric_limits<float>::quiet_NaN(), 0.0f}) {
    pcl_hfl::model::ArrayStateDict weights;
    for (const auto& p : structure.parameters()) {
      const std::vector<float> values(static_cast<std::size_t>(p.numel()), fill);
      weights.push_back({p.name, pcl_hfl::io::NdArray::fromBytes(pcl_hfl::io::ScalarType::kFloat32, p.shape,
                                                                  values.data(), values.size() * sizeof(float))});
    }
    pcl_hfl::model::writeStateDict(tmp / "w.pth", weights);
    auto model = std::make_shared<pcl_hfl::HotFormerLoc>(config);
    model->loadWeights(tmp / "w.pth");
    pcl_hfl::DescriptorPipeline pipeline(model);
    pcl_hfl::PreprocessingOptions prep;
    prep.normalize = true;
    pipeline.setPreprocessing(prep);
    const pcl_hfl::PointMatrix cloud = pipeline.prepare(syntheticScene(1, 600));
    EXPECT_THROW(pipeline.describeBatch({cloud}), pcl_hfl::InvalidInputError) << "weights filled with " << fill;
  }
}

// ---- DescribeJob: pcl_hfl_describe's work as a library call ----------------------------------------------------

namespace {

pcl_hfl::ModelSource randomTinyModel(const TempDir& tmp) {
  pcl_hfl::ModelSource source;
  source.config_path = tmp / "tiny.cfg";
  std::ofstream(source.config_path) << tinyModelConfig();
  source.random_weights = true;
  source.seed = 5;
  source.normalize_points = true;
  return source;
}

}  // namespace

// One file per input, each holding what the pipeline itself gives that cloud; an unreadable input is counted and
// reported, the others written; a resumed run skips what is done and redoes nothing.
TEST(DescribeJob, WritesOneFilePerInputEqualToThePipelineAndResumes) {
  const TempDir tmp;
  const pcl_hfl::ModelSource source = randomTinyModel(tmp);
  std::filesystem::create_directories(tmp / "out");
  std::vector<std::string> inputs;
  for (unsigned seed : {1u, 2u, 3u}) {
    inputs.push_back(tmp / ("scene" + std::to_string(seed) + ".pcd"));
    writeScenePcd(inputs.back(), seed, 800);
  }
  inputs.push_back(tmp / "missing.pcd");
  pcl_hfl::DescribeJob job(source, inputs, tmp / "out", {});
  ASSERT_EQ(job.getTargets().size(), 4u);
  EXPECT_EQ(job.getTargets()[0], tmp / "out/scene1.desc");
  std::vector<std::string> messages;
  std::size_t last_progress = 0;
  pcl_hfl::DescribeJobHooks hooks;
  hooks.message = [&](const std::string& line) { messages.push_back(line); };
  hooks.progress = [&](std::size_t finished, std::size_t total) {
    EXPECT_EQ(total, 4u);
    last_progress = finished;
  };
  const pcl_hfl::DescribeJobSummary first = job.run(hooks);
  EXPECT_EQ(first.done, 3u);
  EXPECT_EQ(first.failed, 1u);
  EXPECT_EQ(first.skipped, 0u);
  EXPECT_EQ(last_progress, 4u);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_NE(messages[0].find("missing.pcd"), std::string::npos) << messages[0];

  const pcl_hfl::LoadedModel loaded = pcl_hfl::loadModel(source);
  pcl_hfl::DescriptorPipeline pipeline(loaded.model);
  pipeline.setPreprocessing(loaded.preprocessing);
  for (std::size_t i = 0; i < 3; ++i) {
    const pcl_hfl::io::DescriptorSet written = pcl_hfl::io::readDescriptorFile(job.getTargets()[i]);
    ASSERT_EQ(written.size(), 1u);
    EXPECT_EQ(written.names[0], inputs[i]);
    EXPECT_TRUE(written.model == loaded.identity);
    const std::vector<float> expected =
        pipeline.describeBatch({pipeline.prepare(pcl_hfl::io::loadPointsPCD(inputs[i]).points)});
    ASSERT_EQ(expected.size(), written.data.size());
    for (std::size_t k = 0; k < expected.size(); ++k) ASSERT_EQ(written.data[k], expected[k]) << i << " " << k;
  }
  EXPECT_FALSE(std::filesystem::exists(job.getTargets()[3]));

  pcl_hfl::DescribeJobOptions resume;
  resume.resume = true;
  const pcl_hfl::DescribeJobSummary again = pcl_hfl::DescribeJob(source, inputs, tmp / "out", resume).run();
  EXPECT_EQ(again.skipped, 3u);
  EXPECT_EQ(again.done, 0u);
  EXPECT_EQ(again.failed, 1u);
}

// Combined: one database in input order; resumed, only the new input is described; in memory nothing is written.
TEST(DescribeJob, CombinedDatabaseResumesAndInMemoryWritesNothing) {
  const TempDir tmp;
  const pcl_hfl::ModelSource source = randomTinyModel(tmp);
  std::vector<std::string> inputs;
  for (unsigned seed : {4u, 5u, 6u}) {
    inputs.push_back(tmp / ("s" + std::to_string(seed) + ".pcd"));
    writeScenePcd(inputs.back(), seed, 700);
  }
  pcl_hfl::DescribeJobOptions combined;
  combined.combine = true;
  EXPECT_EQ(pcl_hfl::DescribeJob(source, {inputs[0], inputs[1]}, tmp / "db.desc", combined).run().done, 2u);
  combined.resume = true;
  const pcl_hfl::DescribeJobSummary resumed = pcl_hfl::DescribeJob(source, inputs, tmp / "db.desc", combined).run();
  EXPECT_EQ(resumed.skipped, 2u);
  EXPECT_EQ(resumed.done, 1u);
  const pcl_hfl::io::DescriptorSet db = pcl_hfl::io::readDescriptorFile(tmp / "db.desc");
  EXPECT_EQ(db.names, inputs);

  pcl_hfl::DescribeJobOptions memory;
  memory.in_memory = true;
  pcl_hfl::DescribeJob in_memory(source, inputs, tmp / "never.desc", memory);
  EXPECT_EQ(in_memory.run().done, 3u);
  EXPECT_FALSE(std::filesystem::exists(tmp / "never.desc"));
  EXPECT_EQ(in_memory.getCombined().names, inputs);
  EXPECT_EQ(in_memory.getCombined().data, db.data);  // batch size 1: a cloud's descriptor is its own
}

TEST(DescribeJob, RefusesLayoutsThatCannotBe) {
  const TempDir tmp;
  const pcl_hfl::ModelSource source = randomTinyModel(tmp);
  const std::string a = tmp / "a/scan.pcd", b = tmp / "b/scan.pcd";
  const auto refused = [&](std::vector<std::string> inputs, const std::string& out, pcl_hfl::DescribeJobOptions o,
                           const std::string& why) {
    try {
      pcl_hfl::DescribeJob(source, std::move(inputs), out, o);
      ADD_FAILURE() << "accepted: " << why;
    } catch (const pcl_hfl::InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  };
  std::filesystem::create_directories(tmp / "out");
  refused({}, tmp / "out", {}, "no input clouds");
  refused({a, b}, tmp / "out", {}, "would both write");
  refused({a, b}, tmp / "nodir", {}, "existing directory");
  pcl_hfl::DescribeJobOptions combined;
  combined.combine = true;
  refused({a}, tmp / "out", combined, "is a directory");
  pcl_hfl::DescribeJobOptions text;
  text.format = pcl_hfl::io::DescriptorFileFormat::kText;  // text is always one file
  refused({a, b}, tmp / "out", text, "is a directory");
  pcl_hfl::DescribeJobOptions yaw;
  yaw.resume = true;
  yaw.yaw_seed = 3;
  refused({a}, tmp / "x.desc", yaw, "cannot be resumed");
  pcl_hfl::DescribeJobOptions batch;
  batch.batch_size = 0;
  refused({a}, tmp / "x.desc", batch, "batch size");
}
