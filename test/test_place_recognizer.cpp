// SPDX-License-Identifier: BSD-3-Clause
// The place-recognition facade: add / query / exclude-recent / thresholds / save-load round trip / model refusal.
#include <pcl_hfl/place_recognizer.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <thread>

#include <spawn.h>
#include <sys/wait.h>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "synthetic_scenes.h"

extern char** environ;

using pcl_hfl::PlaceRecognizer;
using pcl_hfl_test::syntheticScene;
namespace fs = std::filesystem;

namespace {

constexpr int kScenes = 6;

PlaceRecognizer::Options tinyConfig(const pcl_hfl_test::TinyModel& model, std::uint64_t seed = 3) {
  PlaceRecognizer::Options c;
  c.model.config_path = model.config_path;
  c.model.weights_path = model.weights_path;
  c.model.random_weights = model.weights_path.empty();
  c.model.seed = seed;
  c.model.normalize_points = true;  // as the fixture's evaluation pipeline (raw clouds in metres)
  return c;
}

pcl_hfl::retrieval::Position positionOf(int i) {
  pcl_hfl::retrieval::Position p;
  p.x = 100.0 * i + 0.25;
  p.y = -3.5 * i;
  p.z = i;
  p.has_z = true;
  return p;
}

// A full pose for scene i: positionOf(i), turned about z and tilted, so that its rotation matters.
Eigen::Isometry3d worldOf(int i) {
  const pcl_hfl::retrieval::Position p = positionOf(i);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translate(Eigen::Vector3d(p.x, p.y, p.z));
  t.rotate(Eigen::AngleAxisd(0.4 * i + 0.1, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()));
  return t;
}

// The same place seen from elsewhere: a rigid translation, which the bbox normalization removes.
pcl_hfl::PointMatrix shifted(const pcl_hfl::PointMatrix& m) {
  pcl_hfl::PointMatrix s = m;
  s.col(0).array() += 12.0f;
  s.col(1).array() -= 7.0f;
  s.col(2).array() += 1.5f;
  return s;
}

class PlaceRecognizerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = pcl_hfl_test::tinyModel(tmp_);
    for (int i = 0; i < kScenes; ++i) scenes_.push_back(syntheticScene(static_cast<unsigned>(i)));
  }
  PlaceRecognizer filled(const PlaceRecognizer::Options& config) {
    PlaceRecognizer r(config);
    for (int i = 0; i < kScenes; ++i) EXPECT_EQ(r.addScan(scenes_[i], positionOf(i)), static_cast<std::size_t>(i));
    return r;
  }
  pcl_hfl_test::TempDir tmp_;
  pcl_hfl_test::TinyModel model_;
  std::vector<pcl_hfl::PointMatrix> scenes_;
};

TEST_F(PlaceRecognizerTest, QueryFindsTheSamePlaceWithItsPosition) {
  PlaceRecognizer r = filled(tinyConfig(model_));
  EXPECT_EQ(r.size(), static_cast<std::size_t>(kScenes));
  EXPECT_EQ(r.getName(2), "scan2");
  EXPECT_EQ(r.getDescriptorSize(), 256);
  for (int i = 0; i < kScenes; ++i) {
    const auto matches = r.query(shifted(scenes_[i]), 3);
    ASSERT_EQ(matches.size(), 3u);
    EXPECT_EQ(matches[0].id, static_cast<std::size_t>(i));
    EXPECT_EQ(matches[0].name, "scan" + std::to_string(i));
    // A moved copy of a place is far closer to it than any other place.
    EXPECT_LT(matches[0].distance, 0.05f * matches[1].distance);
    ASSERT_TRUE(matches[0].position.has_value());
    EXPECT_EQ(matches[0].position->x, positionOf(i).x);
    EXPECT_EQ(matches[0].position->z, positionOf(i).z);
    // The distances are those of the descriptors themselves.
    const auto q = r.describe(shifted(scenes_[i]));
    const float* d = r.getIndex().getDescriptor(matches[1].id);
    double sq = 0.0;
    for (int j = 0; j < 256; ++j) sq += (q[j] - d[j]) * (q[j] - d[j]);
    EXPECT_NEAR(matches[1].distance, std::sqrt(sq), 1e-4);
  }
  // Default k is Options::top_k (1).
  EXPECT_EQ(r.query(scenes_[0]).size(), 1u);
}

TEST_F(PlaceRecognizerTest, PclCloudsAndDescriptorsGiveTheSameMapAsPointMatrices) {
  PlaceRecognizer a(tinyConfig(model_)), b(tinyConfig(model_));
  const auto cloud = pcl_hfl_test::toPclCloud(scenes_[1]);
  a.addScan(cloud, std::nullopt, "pcl");
  b.addDescriptor(b.describe(scenes_[1]), std::nullopt, "pcl");
  const auto ids = b.addScans({scenes_[2], scenes_[3]}, {"two", "three"});
  EXPECT_EQ(ids, (std::vector<std::size_t>{1, 2}));
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(std::vector<float>(a.getIndex().getDescriptor(0), a.getIndex().getDescriptor(0) + 256),
            std::vector<float>(b.getIndex().getDescriptor(0), b.getIndex().getDescriptor(0) + 256));
  // addScans with batch size 1 is addScan one at a time.
  const auto three = b.describe(scenes_[3]);
  EXPECT_EQ(std::vector<float>(b.getIndex().getDescriptor(2), b.getIndex().getDescriptor(2) + 256), three);
  EXPECT_FALSE(b.getPosition(1).has_value());
  b.setPosition(1, positionOf(1));
  EXPECT_EQ(b.getPosition(1)->x, positionOf(1).x);
  EXPECT_EQ(b.find("three"), std::optional<std::size_t>(2));
}

TEST_F(PlaceRecognizerTest, BadScansAndNamesLeaveTheMapUnchanged) {
  PlaceRecognizer r(tinyConfig(model_));
  r.addScan(scenes_[0], std::nullopt, "a");
  EXPECT_THROW(r.addScan(scenes_[1], std::nullopt, "a"), pcl_hfl::InvalidInputError);
  EXPECT_THROW(r.addScan(pcl_hfl::PointMatrix(0, 3)), pcl_hfl::InvalidInputError);
  EXPECT_THROW(r.addScan(scenes_[1], std::nullopt, "x,y"), pcl_hfl::InvalidInputError);
  try {
    r.addScans({scenes_[1], pcl_hfl::PointMatrix(0, 3)});
    FAIL() << "an empty cloud was accepted";
  } catch (const pcl_hfl::InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("cloud 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(r.addScans({scenes_[1], scenes_[2]}, {"b", "b"}), pcl_hfl::InvalidInputError);
  EXPECT_THROW(r.addDescriptor(std::vector<float>(10, 0.f)), pcl_hfl::InvalidInputError);
  EXPECT_THROW(r.queryDescriptor(std::vector<float>(10, 0.f)), pcl_hfl::InvalidInputError);
  EXPECT_EQ(r.size(), 1u);
  EXPECT_THROW(r.setPosition(5, positionOf(0)), pcl_hfl::InvalidInputError);

  PlaceRecognizer::Options bad = tinyConfig(model_);
  bad.top_k = 0;
  EXPECT_THROW(PlaceRecognizer{bad}, pcl_hfl::InvalidInputError);
  bad = tinyConfig(model_);
  bad.exclude_recent = -1;
  EXPECT_THROW(r.setOptions(bad), pcl_hfl::InvalidInputError);
}

TEST_F(PlaceRecognizerTest, ExcludeRecentDropsTheLastScansFromTheCandidates) {
  PlaceRecognizer::Options config = tinyConfig(model_);
  config.exclude_recent = 2;
  PlaceRecognizer r = filled(config);
  // Independently: the exact ranking over all scans, without the last two.
  const auto q = r.describe(scenes_[5]);
  const auto all = r.getIndex().searchExact(q.data(), 1, kScenes)[0];
  std::vector<std::size_t> expected;
  for (const auto& m : all)
    if (m.id < kScenes - 2) expected.push_back(m.id);
  const auto got = r.queryDescriptor(q, kScenes);
  ASSERT_EQ(got.size(), expected.size());
  for (std::size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i].id, expected[i]);
  EXPECT_EQ(r.query(scenes_[1])[0].id, 1u);  // older scans are still found

  config.exclude_recent = kScenes;  // everything is recent
  r.setOptions(config);
  EXPECT_TRUE(r.query(scenes_[1], 3).empty());
}

TEST_F(PlaceRecognizerTest, MaxDistanceDropsFarMatches) {
  PlaceRecognizer::Options config = tinyConfig(model_);
  PlaceRecognizer r = filled(config);
  const auto matches = r.query(scenes_[3], kScenes);
  ASSERT_EQ(matches.size(), static_cast<std::size_t>(kScenes));
  config.max_distance = 0.5f * (matches[0].distance + matches[1].distance);
  r.setOptions(config);
  const auto near = r.query(scenes_[3], kScenes);
  ASSERT_EQ(near.size(), 1u);
  EXPECT_EQ(near[0].id, 3u);
}

TEST_F(PlaceRecognizerTest, SaveLoadRoundTripKeepsEverything) {
  PlaceRecognizer::Options config = tinyConfig(model_);
  config.exclude_recent = 1;
  config.max_distance = 1.25f;
  config.index.mode = pcl_hfl::retrieval::SearchMode::kInt8;
  PlaceRecognizer r = filled(config);
  const std::string dir = tmp_ / "map";
  r.save(dir);
  r.save(dir);  // a second save replaces the first generation
  int generations = 0;
  for (const auto& e : fs::directory_iterator(dir)) generations += e.path().filename().string().rfind("map-", 0) == 0;
  EXPECT_EQ(generations, 1);
  EXPECT_TRUE(fs::is_symlink(dir + "/current"));
  for (const char* f : {"descriptors.desc", "index.hfli", "positions.csv", "recognizer.json"})
    EXPECT_TRUE(fs::exists(dir + "/current/" + f)) << f;

  const PlaceRecognizer::Options saved = PlaceRecognizer::loadOptions(dir);
  EXPECT_EQ(saved.exclude_recent, 1);
  EXPECT_EQ(saved.max_distance, 1.25f);
  EXPECT_EQ(saved.index.mode, pcl_hfl::retrieval::SearchMode::kInt8);
  EXPECT_EQ(saved.model.config_path, config.model.config_path);
  EXPECT_EQ(saved.model.seed, config.model.seed);

  PlaceRecognizer back(saved);
  back.load(dir);
  ASSERT_EQ(back.size(), r.size());
  for (std::size_t i = 0; i < r.size(); ++i) {
    EXPECT_EQ(back.getName(i), r.getName(i));
    EXPECT_EQ(std::vector<float>(back.getIndex().getDescriptor(i), back.getIndex().getDescriptor(i) + 256),
              std::vector<float>(r.getIndex().getDescriptor(i), r.getIndex().getDescriptor(i) + 256));
    ASSERT_TRUE(back.getPosition(i).has_value());
    EXPECT_EQ(back.getPosition(i)->y, positionOf(static_cast<int>(i)).y);
  }
  const auto m1 = r.query(scenes_[2], 3), m2 = back.query(scenes_[2], 3);
  ASSERT_EQ(m1.size(), m2.size());
  for (std::size_t i = 0; i < m1.size(); ++i) {
    EXPECT_EQ(m1[i].id, m2[i].id);
    EXPECT_EQ(m1[i].distance, m2[i].distance);
  }
  // The loaded map keeps growing.
  EXPECT_EQ(back.addScan(scenes_[0], std::nullopt, "again"), static_cast<std::size_t>(kScenes));

  // The descriptors file is an ordinary .desc of the same model, and positions.csv reads back.
  const auto desc = pcl_hfl::io::readDescriptorFile(dir + "/current/descriptors.desc");
  EXPECT_EQ(desc.size(), static_cast<std::size_t>(kScenes));
  EXPECT_EQ(desc.model, r.getModelIdentity());
  const auto positions = pcl_hfl::retrieval::readPositionsCsv(dir + "/current/positions.csv");
  ASSERT_EQ(positions.size(), static_cast<std::size_t>(kScenes));
  EXPECT_EQ(positions[4].position.x, positionOf(4).x);
}

TEST_F(PlaceRecognizerTest, SavedMapKeepsTheCropOverride) {
  // A map made with a crop override reloads with the same model (the saved config used to drop crop_radius, so
  // the reloaded recognizer had another identity and load() refused its own map).
  PlaceRecognizer::Options config = tinyConfig(model_);
  config.model.crop_radius = 4.0;
  PlaceRecognizer r = filled(config);
  const std::string dir = tmp_ / "cropped";
  r.save(dir);
  const PlaceRecognizer::Options saved = PlaceRecognizer::loadOptions(dir);
  ASSERT_TRUE(saved.model.crop_radius.has_value());
  EXPECT_EQ(*saved.model.crop_radius, 4.0);
  PlaceRecognizer back(saved);
  EXPECT_EQ(back.getModelIdentity(), r.getModelIdentity());
  EXPECT_NO_THROW(back.load(dir));
  EXPECT_EQ(back.size(), r.size());
}

TEST_F(PlaceRecognizerTest, VerifyReRanksAndGivesTheRelativePose) {
  // The query is scene 3 seen from 2 m / 1 m away, turned by 30 degrees: verification registers it to scan 3 and
  // returns the pose that maps the query into scan 3's frame and, as the scans were added with full poses, the
  // query's pose in the map frame; the map keeps doing so after save/load.
  PlaceRecognizer::Options config = tinyConfig(model_);
  config.verify = true;
  config.verify_k = kScenes;
  PlaceRecognizer r(config);
  std::vector<pcl_hfl::PointMatrix> dense;
  for (int i = 0; i < kScenes; ++i) {
    dense.push_back(syntheticScene(static_cast<unsigned>(i), 8000));
    r.addScan(dense.back(), pcl_hfl::retrieval::positionFromPose(worldOf(i)));
  }
  Eigen::Matrix4d scan_T_query = Eigen::Matrix4d::Identity();
  const double yaw = 30.0 * M_PI / 180.0;
  scan_T_query.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  scan_T_query.topRightCorner<3, 1>() << 2.0, 1.0, 0.0;
  const Eigen::Matrix4d query_T_scan = scan_T_query.inverse();
  pcl_hfl::PointMatrix query = dense[3];
  for (Eigen::Index i = 0; i < query.rows(); ++i) {
    const Eigen::Vector4d p(dense[3](i, 0), dense[3](i, 1), dense[3](i, 2), 1.0);
    query.row(i) = (query_T_scan * p).head<3>().cast<float>().transpose();
  }
  auto check = [&](const PlaceRecognizer& rec) {
    const auto m = rec.query(query, 2);
    ASSERT_EQ(m.size(), 2u);
    EXPECT_EQ(m[0].id, 3u);
    ASSERT_TRUE(m[0].verification.has_value());
    EXPECT_TRUE(m[0].verification->verified) << "fitness " << m[0].verification->fitness;
    const Eigen::Matrix4d& got = m[0].verification->candidate_T_query;
    EXPECT_LT((got.topRightCorner<3, 1>() - scan_T_query.topRightCorner<3, 1>()).norm(), 0.5) << got;
    const double yaw_got = std::atan2(got(1, 0), got(0, 0));
    EXPECT_LT(std::abs(yaw_got - yaw) * 180.0 / M_PI, 3.0);
    // world_T_query is world_T_scan * scan_T_query, with the registration's scan_T_query.
    ASSERT_TRUE(m[0].world_T_query.has_value());
    EXPECT_TRUE(m[0].world_T_query->matrix().isApprox(worldOf(3).matrix() * got, 1e-9));
    const Eigen::Isometry3d want = worldOf(3) * Eigen::Isometry3d(scan_T_query);
    EXPECT_LT((m[0].world_T_query->translation() - want.translation()).norm(), 0.5);
  };
  check(r);
  EXPECT_FALSE(r.queryDescriptor(r.describe(query), 1).at(0).verification.has_value());
  const std::string dir = tmp_ / "verifying";
  r.save(dir);
  EXPECT_TRUE(fs::exists(dir + "/current/submaps/3.pcd"));
  const PlaceRecognizer::Options saved = PlaceRecognizer::loadOptions(dir);
  EXPECT_TRUE(saved.verify);
  EXPECT_EQ(saved.verify_k, kScenes);
  PlaceRecognizer back(saved);
  back.load(dir);
  check(back);
}

TEST_F(PlaceRecognizerTest, LoadRefusesAnotherModelAndBrokenMaps) {
  PlaceRecognizer r = filled(tinyConfig(model_));
  const std::string dir = tmp_ / "map";
  r.save(dir);

  // Another model: different (random) weights.
  PlaceRecognizer::Options other = tinyConfig(model_);
  other.model.weights_path.clear();
  other.model.random_weights = true;
  other.model.seed = 99;
  PlaceRecognizer stranger(other);
  stranger.addScan(scenes_[0]);
  try {
    stranger.load(dir);
    FAIL() << "a map of another model was loaded";
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find(dir), std::string::npos) << e.what();
  }
  EXPECT_EQ(stranger.size(), 1u);  // its own map is kept

  EXPECT_THROW(r.load(tmp_ / "nowhere"), pcl_hfl::IOError);
  // A truncated index is refused and the current map stays.
  const std::string index = dir + "/current/index.hfli";
  const std::string bytes = pcl_hfl::io::readFile(index);
  std::ofstream(index, std::ios::binary | std::ios::trunc).write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  EXPECT_THROW(r.load(dir), pcl_hfl::FormatError);
  EXPECT_EQ(r.size(), static_cast<std::size_t>(kScenes));
  std::ofstream(dir + "/current/recognizer.json", std::ios::trunc) << "{\"format\":\"something else\"}";
  EXPECT_THROW(PlaceRecognizer::loadOptions(dir), pcl_hfl::FormatError);
}

// SIGKILL at random moments of save() (a child process of this test binary saving in a loop) always leaves a map
// that loads, holding at least what the last complete save held.
TEST_F(PlaceRecognizerTest, KilledSavesAlwaysLeaveACompleteMap) {
  if (const char* dir = std::getenv("PCL_HFL_SAVE_LOOP_DIR")) {  // the child: grow and save until killed
    PlaceRecognizer r = filled(tinyConfig(model_));
    for (int i = 0;; ++i) {
      r.addScan(scenes_[static_cast<std::size_t>(i % kScenes)], positionOf(i), "loop" + std::to_string(i));
      r.save(dir);
    }
  }
  const std::string map = tmp_ / "map";
  filled(tinyConfig(model_)).save(map);
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  const std::string child = "PCL_HFL_SAVE_LOOP_DIR='" + map + "' exec '" + self +
                            "' --gtest_filter=PlaceRecognizerTest.KilledSavesAlwaysLeaveACompleteMap >/dev/null 2>&1";
  // Generation folders other than the one `current` names: saves in progress, or interrupted by a kill.
  const auto otherGenerations = [&map] {
    std::set<std::string> out;
    std::error_code ec;
    const std::string current = fs::read_symlink(fs::path(map) / "current", ec).string();
    for (const auto& e : fs::directory_iterator(map, ec)) {
      const std::string name = e.path().filename().string();
      if (name.rfind("map-", 0) == 0 && name != current) out.insert(name);
    }
    return out;
  };
  const auto newSaveStarted = [&](const std::set<std::string>& before) {
    for (const auto& g : otherGenerations())
      if (!before.count(g)) return true;
    return false;
  };
  std::mt19937 rng(4);
  std::size_t last = kScenes;
  int inside_saves = 0;
  for (int i = 0; i < 8; ++i) {
    const std::set<std::string> before = otherGenerations();
    const char* argv[] = {"/bin/sh", "-c", child.c_str(), nullptr};
    pid_t pid = 0;
    ASSERT_EQ(::posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ), 0);
    // Wait for a save to start, then kill somewhere in it (or soon after: saves of a few scans take milliseconds).
    for (int waited = 0; waited < 120000 && !newSaveStarted(before); ++waited)
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(0, 20000)(rng)));
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    inside_saves += newSaveStarted(before);
    PlaceRecognizer loaded(tinyConfig(model_));
    ASSERT_NO_THROW(loaded.load(map)) << "after kill " << i;
    // A complete map: the parent's or one of a child's saves. Each child starts again from the kScenes scans, so a
    // child killed sooner than the one before leaves a smaller map: sizes need not grow from kill to kill.
    EXPECT_GE(loaded.size(), static_cast<std::size_t>(kScenes)) << "after kill " << i;
    last = loaded.size();
  }
  std::cerr << "note: " << inside_saves << " of 8 kills interrupted a save; the last map held " << last << " scans\n";
  EXPECT_GT(inside_saves, 0) << "no kill landed inside a save: the test checked nothing of interrupted saves";
  // Temporary links of killed saves are removed by the next save.
  filled(tinyConfig(model_)).save(map);
  for (const auto& e : fs::directory_iterator(map))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

}  // namespace
