// The place-recognition facade: add / query / exclude-recent / thresholds / save-load round trip / model refusal.
#include <pcl_hfl/place_recognizer.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "synthetic_scenes.h"

using pcl_hfl::PlaceRecognizer;
using pcl_hfl_test::syntheticScene;
namespace fs = std::filesystem;

namespace {

constexpr int kScenes = 6;

PlaceRecognizer::Config tinyConfig(const pcl_hfl_test::TinyModel& model, std::uint64_t seed = 3) {
  PlaceRecognizer::Config c;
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

// The same place seen from elsewhere: a rigid translation, which the bbox normalisation removes.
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
  PlaceRecognizer filled(const PlaceRecognizer::Config& config) {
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
  // Default k is Config::top_k (1).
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

  PlaceRecognizer::Config bad = tinyConfig(model_);
  bad.top_k = 0;
  EXPECT_THROW(PlaceRecognizer{bad}, pcl_hfl::InvalidInputError);
  bad = tinyConfig(model_);
  bad.exclude_recent = -1;
  EXPECT_THROW(r.setConfig(bad), pcl_hfl::InvalidInputError);
}

TEST_F(PlaceRecognizerTest, ExcludeRecentDropsTheLastScansFromTheCandidates) {
  PlaceRecognizer::Config config = tinyConfig(model_);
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
  r.setConfig(config);
  EXPECT_TRUE(r.query(scenes_[1], 3).empty());
}

TEST_F(PlaceRecognizerTest, MaxDistanceDropsFarMatches) {
  PlaceRecognizer::Config config = tinyConfig(model_);
  PlaceRecognizer r = filled(config);
  const auto matches = r.query(scenes_[3], kScenes);
  ASSERT_EQ(matches.size(), static_cast<std::size_t>(kScenes));
  config.max_distance = 0.5f * (matches[0].distance + matches[1].distance);
  r.setConfig(config);
  const auto near = r.query(scenes_[3], kScenes);
  ASSERT_EQ(near.size(), 1u);
  EXPECT_EQ(near[0].id, 3u);
}

TEST_F(PlaceRecognizerTest, SaveLoadRoundTripKeepsEverything) {
  PlaceRecognizer::Config config = tinyConfig(model_);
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

  const PlaceRecognizer::Config saved = PlaceRecognizer::loadConfig(dir);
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
  PlaceRecognizer::Config config = tinyConfig(model_);
  config.model.crop_radius = 4.0;
  PlaceRecognizer r = filled(config);
  const std::string dir = tmp_ / "cropped";
  r.save(dir);
  const PlaceRecognizer::Config saved = PlaceRecognizer::loadConfig(dir);
  ASSERT_TRUE(saved.model.crop_radius.has_value());
  EXPECT_EQ(*saved.model.crop_radius, 4.0);
  PlaceRecognizer back(saved);
  EXPECT_EQ(back.getModelIdentity(), r.getModelIdentity());
  EXPECT_NO_THROW(back.load(dir));
  EXPECT_EQ(back.size(), r.size());
}

TEST_F(PlaceRecognizerTest, LoadRefusesAnotherModelAndBrokenMaps) {
  PlaceRecognizer r = filled(tinyConfig(model_));
  const std::string dir = tmp_ / "map";
  r.save(dir);

  // Another model: different (random) weights.
  PlaceRecognizer::Config other = tinyConfig(model_);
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
  EXPECT_THROW(PlaceRecognizer::loadConfig(dir), pcl_hfl::FormatError);
}

}  // namespace
