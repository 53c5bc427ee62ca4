// SPDX-License-Identifier: BSD-3-Clause
// Manifest, tuples, batch sampler, augmentations and LR schedule of the training library (no LibTorch needed).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <set>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <pcl_hfl/evaluation/place_recognition_evaluation.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/training/augmentation.h>
#include <pcl_hfl/training/batch_sampler.h>
#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/training/lr_schedule.h>

#include "synthetic_scenes.h"
#include "test_support.h"
#include "io/torch_archive.h"
#include "training/cloud_store.h"
#include "training/scheduler_state.h"
#include "training/validation_ranking.h"

using namespace pcl_hfl;
using namespace pcl_hfl::training;
using namespace pcl_hfl::datasets;

namespace {

using pcl_hfl_test::TempDir;

void writeText(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

std::vector<ManifestEntry> randomEntries(int n, std::uint64_t seed, double extent, int runs = 1) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, extent);
  std::vector<ManifestEntry> e(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    e[i].file = "c" + std::to_string(i);
    e[i].x = u(rng);
    e[i].y = u(rng);
    e[i].run = "r" + std::to_string(i % runs);
  }
  return e;
}

PointMatrix randomCloud(int n, std::uint64_t seed, float scale = 20.0f) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  PointMatrix p(n, 3);
  for (int i = 0; i < n; ++i) p.row(i) << u(rng), u(rng), 0.2f * u(rng);
  return p;
}

}  // namespace

TEST(TrainingManifest, ReadsHeaderInAnyOrderAndResolvesRelativePaths) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  writeText(dir + "/m.csv",
            "# comment\n"
            "split,run,file,y,x\n"
            "val,a,scans/0.pcd,2.5,1.5\n"
            "\n"
            ",b,/abs/1.pcd,-3,4\n");
  const auto m = DatasetManifest::fromCsv(dir + "/m.csv");
  ASSERT_EQ(m.entries.size(), 2u);
  EXPECT_EQ(m.entries[0].file, dir + "/scans/0.pcd");
  EXPECT_DOUBLE_EQ(m.entries[0].x, 1.5);
  EXPECT_DOUBLE_EQ(m.entries[0].y, 2.5);
  EXPECT_EQ(m.entries[0].run, "a");
  EXPECT_EQ(m.entries[0].split, "val");
  EXPECT_FALSE(m.entries[0].has_z);
  EXPECT_EQ(m.entries[1].file, "/abs/1.pcd");
  EXPECT_EQ(m.entries[1].split, "train");  // empty split field = the default
  EXPECT_EQ(m.split("val").size(), 1u);
  EXPECT_EQ(m.split("train").size(), 1u);
}

TEST(TrainingManifest, PositionalRowsAndRoundTrip) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  writeText(dir + "/m.csv", "a.pcd,1,2,3\nb.pcd,4,5\n");
  const auto m = DatasetManifest::fromCsv(dir + "/m.csv");
  ASSERT_EQ(m.entries.size(), 2u);
  EXPECT_TRUE(m.entries[0].has_z);
  EXPECT_DOUBLE_EQ(m.entries[0].z, 3.0);
  EXPECT_FALSE(m.entries[1].has_z);
  m.writeCsv(dir + "/out.csv");
  const auto back = DatasetManifest::fromCsv(dir + "/out.csv");
  ASSERT_EQ(back.entries.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(back.entries[i].file, m.entries[i].file);  // absolute after the first read
    EXPECT_DOUBLE_EQ(back.entries[i].x, m.entries[i].x);
    EXPECT_EQ(back.entries[i].has_z, m.entries[i].has_z);
    EXPECT_EQ(back.entries[i].split, m.entries[i].split);
  }
}

TEST(TrainingManifest, ErrorsNameFileAndLine) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  writeText(dir + "/bad.csv", "file,x,y\na.pcd,1,zz\n");
  try {
    DatasetManifest::fromCsv(dir + "/bad.csv");
    FAIL() << "no error";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what();
  }
  writeText(dir + "/col.csv", "file,x,y,heading\n");
  EXPECT_THROW(DatasetManifest::fromCsv(dir + "/col.csv"), FormatError);
  writeText(dir + "/nox.csv", "file,y\n");
  EXPECT_THROW(DatasetManifest::fromCsv(dir + "/nox.csv"), FormatError);
  writeText(dir + "/empty.csv", "# nothing\n");
  EXPECT_THROW(DatasetManifest::fromCsv(dir + "/empty.csv"), FormatError);
  EXPECT_THROW(DatasetManifest::fromCsv(dir + "/missing.csv"), IOError);
}

TEST(TrainingManifest, FromKittiPosesMarksAContiguousValidationStretch) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  ::mkdir((dir + "/scans").c_str(), 0755);
  std::string poses;
  for (int i = 0; i < 10; ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "%s/scans/%06d.pcd", dir.c_str(), i);
    writeText(name, "");
    poses += "1 0 0 " + std::to_string(10 * i) + " 0 1 0 " + std::to_string(-i) + " 0 0 1 0.5\n";
  }
  writeText(dir + "/optimized_poses.txt", poses);
  const auto m = manifestFromKittiPoses(dir, "optimized_poses.txt", "seq", 0.4, 0.7);
  ASSERT_EQ(m.entries.size(), 10u);
  for (int i = 0; i < 10; ++i) {
    EXPECT_DOUBLE_EQ(m.entries[i].x, 10.0 * i);
    EXPECT_DOUBLE_EQ(m.entries[i].y, -i);
    EXPECT_DOUBLE_EQ(m.entries[i].z, 0.5);
    EXPECT_EQ(m.entries[i].run, "seq");
    EXPECT_EQ(m.entries[i].split, (i >= 4 && i < 7) ? "val" : "train") << i;
  }
  EXPECT_THROW(manifestFromKittiPoses(dir, "optimized_poses.txt", "", 0.7, 0.4), InvalidInputError);
  writeText(dir + "/short.txt", "1 0 0 1 0 1\n");
  EXPECT_THROW(manifestFromKittiPoses(dir, "short.txt"), FormatError);
  writeText(dir + "/many.txt", poses + poses);  // 20 poses, 10 scans
  EXPECT_THROW(manifestFromKittiPoses(dir, "many.txt"), InvalidInputError);
}

TEST(TrainingTuples, MatchBruteForceDistances) {
  auto e = randomEntries(400, 7, 500.0, 3);
  // Negative cells (their packing was undefined behaviour, found by UBSan) and coordinates beyond any cell index.
  for (std::size_t i = 0; i < 100; ++i) e[i].x -= 600.0, e[i].y -= 600.0;
  for (double far : {1e300, -1e300, 1e300}) {
    ManifestEntry m;
    m.x = m.y = far;
    e.push_back(m);
  }
  for (bool skip : {false, true}) {
    TupleOptions o;
    o.skip_same_run = skip;
    const auto t = buildTuples(e, o);
    ASSERT_EQ(t.size(), e.size());
    for (std::size_t i = 0; i < e.size(); ++i) {
      std::vector<int> pos, nn;
      for (std::size_t j = 0; j < e.size(); ++j) {
        const double d = std::hypot(e[i].x - e[j].x, e[i].y - e[j].y);
        if (d < 60.0) nn.push_back(static_cast<int>(j));
        if (j != i && d < 15.0 && !(skip && e[i].run == e[j].run)) pos.push_back(static_cast<int>(j));
      }
      ASSERT_EQ(t.positives[i], pos) << i;
      ASSERT_EQ(t.non_negatives[i], nn) << i;
    }
  }
  TupleOptions bad;
  bad.negative_distance = 10.0;
  EXPECT_THROW(buildTuples(e, bad), InvalidInputError);
}

TEST(TrainingBatchSampler, PairsArePositivesAndElementsAreUsedOnce) {
  // A line of elements 10 m apart (positives: the neighbours) plus isolated ones that can never appear.
  std::vector<ManifestEntry> e;
  for (int i = 0; i < 101; ++i) {
    ManifestEntry m;
    m.x = 10.0 * i;
    e.push_back(m);
  }
  for (int i = 0; i < 5; ++i) {
    ManifestEntry m;
    m.y = 1000.0 * (i + 1);
    e.push_back(m);
  }
  const auto t = buildTuples(e, TupleOptions());
  BatchSampler sampler(t, 16, 3);
  const auto batches = sampler.epoch();
  std::multiset<int> seen;
  for (std::size_t b = 0; b < batches.size(); ++b) {
    const auto& batch = batches[b];
    ASSERT_EQ(batch.size() % 2, 0u);
    if (b + 1 < batches.size()) EXPECT_EQ(batch.size(), 16u);
    EXPECT_GE(batch.size(), 4u);
    for (std::size_t k = 0; k < batch.size(); k += 2) {
      const auto& pos = t.positives[batch[k]];
      EXPECT_TRUE(std::binary_search(pos.begin(), pos.end(), batch[k + 1]));
      seen.insert(batch[k]);
      seen.insert(batch[k + 1]);
    }
  }
  for (int i = 101; i < 106; ++i) EXPECT_EQ(seen.count(i), 0u);
  // Anchors are always unused; a positive is reused only when all of its element's positives were taken.
  std::size_t repeats = 0;
  for (int v : std::set<int>(seen.begin(), seen.end())) repeats += seen.count(v) - 1;
  EXPECT_LT(repeats, 40u);
  // Seeded: the same seed gives the same epoch, the next epoch differs.
  BatchSampler again(t, 16, 3);
  EXPECT_EQ(again.epoch(), batches);
  EXPECT_NE(again.epoch(), batches);
  // The state round-trips.
  const std::string state = sampler.getState();
  const auto next = sampler.epoch();
  sampler.setState(state);
  EXPECT_EQ(sampler.epoch(), next);
  EXPECT_THROW(BatchSampler(t, 7, 0), InvalidInputError);
}

TEST(TrainingBatchSampler, MasksFollowTheTuples) {
  const auto e = randomEntries(60, 11, 80.0);
  const auto t = buildTuples(e, TupleOptions());
  const std::vector<int> batch = {3, 7, 11, 20, 41, 59};
  const auto m = batchMasks(t, batch);
  ASSERT_EQ(m.size, 6);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) {
      const double d = std::hypot(e[batch[i]].x - e[batch[j]].x, e[batch[i]].y - e[batch[j]].y);
      EXPECT_EQ(m.positives[i * 6 + j], i != j && d < 15.0);
      EXPECT_EQ(m.negatives[i * 6 + j], d >= 60.0);
    }
}

TEST(TrainingCloudStore, CropsAndAlignsAtLoadAsInferenceDoes) {
  // The trainer's clouds get the model's sensor-frame preprocessing (crop, then yaw alignment) once, at load: what
  // preparePoints does to the same file at inference.
  TempDir tmp;
  PointMatrix pts(200, 3);
  for (int i = 0; i < 200; ++i) pts.row(i) << 3.0f + 0.1f * float(i % 50), 1.0f + 0.02f * float(i), 0.01f * float(i % 9);
  pts.row(199) << 80.0f, 0.0f, 0.0f;  // outside the crop
  const std::string file = tmp / "c.pcd";
  pcl::io::savePCDFileBinary(file, pcl_hfl_test::toPclCloud(pts));
  PreprocessingOptions sensor_frame;
  sensor_frame.crop_radius = 30.0;
  sensor_frame.yaw_alignment = YawAlignment::Centroid;
  ManifestEntry e;
  e.file = file;
  std::size_t budget = 1 << 20;
  const CloudStore store({e}, sensor_frame, budget);
  PointMatrix scratch;
  const PointMatrix& loaded = store.get(0, scratch);
  ASSERT_EQ(loaded.rows(), 199);
  EXPECT_NEAR(loaded.col(1).mean(), 0.0, 1e-4);  // the centroid now lies on +x
  EXPECT_GT(loaded.col(0).mean(), 0.0f);
  // Inference's preparePoints on the file and on the loaded cloud (whose crop and alignment are then no-ops) agree.
  EXPECT_LT((preparePoints(loaded, sensor_frame) - preparePoints(pts, sensor_frame)).cwiseAbs().maxCoeff(), 1e-5f);

  // With a height band the store keeps the lowest layer, as preparePoints does; the band is not applied twice (the
  // trainer describes store clouds with it off: a second band would sit on a higher percentile).
  sensor_frame.height_band = 0.03;  // z above 0.03 + the 1st percentile (0.0) goes
  std::size_t budget2 = 1 << 20;
  const CloudStore banded({e}, sensor_frame, budget2);
  const PointMatrix& low = banded.get(0, scratch);
  EXPECT_EQ(low.rows(), 89);  // of the 199 within 30 m, those with z in {0, 0.01, 0.02, 0.03}
  EXPECT_LE(low.col(2).maxCoeff(), 0.03f + 1e-6f);
  PreprocessingOptions no_band = sensor_frame;
  no_band.height_band = 0.0;
  EXPECT_LT((preparePoints(low, no_band) - preparePoints(pts, sensor_frame)).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(TrainingAugmentation, RotationFollowsTheOfficialConvention) {
  PointMatrix p(2, 3);
  p << 1, 0, 0.5, 0, 2, -1;
  rotateAboutZ(p, M_PI / 2);  // p @ R with R = [[0,-1,0],[1,0,0],[0,0,1]]
  EXPECT_NEAR(p(0, 0), 0.0, 1e-6);
  EXPECT_NEAR(p(0, 1), -1.0, 1e-6);
  EXPECT_NEAR(p(1, 0), 2.0, 1e-6);
  EXPECT_NEAR(p(1, 1), 0.0, 1e-6);
  EXPECT_FLOAT_EQ(p(0, 2), 0.5);
}

TEST(TrainingAugmentation, ModeZeroIsTheEvaluationPreprocessing) {
  const auto raw = randomCloud(2000, 5);
  AugmentationOptions o;
  o.mode = 0;
  Augmenter a(o, 1);
  const auto got = a.sample(raw);
  PreprocessingOptions po;
  const auto want = preparePoints(raw, po);
  ASSERT_EQ(got.rows(), want.rows());
  EXPECT_EQ((got - want).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(TrainingAugmentation, JitterIsClippedAndRemovalMovesAtMostTenPercentToTheOrigin) {
  const PointMatrix raw = randomCloud(5000, 9) / 40.0f;  // well inside the unit box: the mask keeps every point
  const PointMatrix norm = raw;
  AugmentationOptions o;
  o.normalize = false;
  o.rotation_deg = 0.0;
  o.translation_sigma = 0.0;
  o.block_probability = 0.0;
  o.remove_max_fraction = 0.0;
  Augmenter jitter(o, 2);
  const auto j = jitter.sample(raw);
  ASSERT_EQ(j.rows(), norm.rows());
  const float max_diff = (j - norm).cwiseAbs().maxCoeff();
  EXPECT_LE(max_diff, 0.002f + 1e-6f);
  EXPECT_GT(max_diff, 0.001f);  // noise really is applied
  o.jitter_sigma = 0.0;
  o.remove_max_fraction = 0.1;
  int removed_total = 0;
  Augmenter remover(o, 3);
  for (int trial = 0; trial < 20; ++trial) {
    const auto r = remover.sample(raw);
    int at_origin = 0;
    for (Eigen::Index i = 0; i < r.rows(); ++i) at_origin += r.row(i).isZero(0.0f);
    EXPECT_LE(at_origin, 500);
    removed_total += at_origin;
  }
  EXPECT_GT(removed_total, 20 * 500 / 4);  // r ~ U(0, 0.1): about 5% on average
}

TEST(TrainingAugmentation, RotationPreservesRadiiAndIsSeeded) {
  const auto raw = randomCloud(3000, 4);
  AugmentationOptions o;
  o.normalize = false;
  o.jitter_sigma = 0.0;
  o.remove_max_fraction = 0.0;
  o.translation_sigma = 0.0;
  o.block_probability = 0.0;
  PointMatrix small = raw / 40.0f;  // inside the unit box at any yaw
  Augmenter a(o, 8), b(o, 8), c(o, 9);
  const auto ra = a.sample(small), rb = b.sample(small), rc = c.sample(small);
  ASSERT_EQ(ra.rows(), small.rows());
  EXPECT_EQ((ra - rb).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_GT((ra - rc).cwiseAbs().maxCoeff(), 1e-3f);
  for (Eigen::Index i = 0; i < small.rows(); i += 97) {
    EXPECT_NEAR(ra.row(i).head<2>().norm(), small.row(i).head<2>().norm(), 1e-5f);
    EXPECT_FLOAT_EQ(ra(i, 2), small(i, 2));
  }
  const std::string state = a.getState();
  const auto next = a.sample(small);
  a.setState(state);
  EXPECT_EQ((a.sample(small) - next).cwiseAbs().maxCoeff(), 0.0f);
}

// The training normalizes as the inference does (normalizePoints): about the sensor, p / crop radius.
TEST(TrainingAugmentation, NormalizesAboutTheSensorWhenAsked) {
  const PointMatrix raw = randomCloud(2000, 5);
  AugmentationOptions o;
  o.mode = 0;  // the normalization and the mask only
  o.normalization_centre = NormalizationCentre::Sensor;
  o.crop_radius = 1000.0;
  Augmenter a(o, 1);
  const auto r = a.sample(raw);
  ASSERT_EQ(r.rows(), raw.rows());
  EXPECT_LT((r - raw / 1000.0f).cwiseAbs().maxCoeff(), 1e-6f);
  o.normalization_centre = NormalizationCentre::BoundingBox;
  EXPECT_NEAR(Augmenter(o, 1).sample(raw).cwiseAbs().maxCoeff(), 1.0, 1e-5);
  o.normalization_centre = NormalizationCentre::Sensor;
  o.crop_radius = 0.0;
  Augmenter no_radius(o, 1);
  EXPECT_THROW(no_radius.sample(raw), pcl_hfl::InvalidInputError);
}

TEST(TrainingAugmentation, BlockRemovalZeroesAnAxisAlignedRectangle) {
  const auto raw = randomCloud(20000, 12);
  AugmentationOptions o;
  o.normalize = true;
  o.jitter_sigma = 0.0;
  o.remove_max_fraction = 0.0;
  o.rotation_deg = 0.0;
  o.translation_sigma = 0.0;
  o.block_probability = 1.0;
  PointMatrix norm = raw;
  normalizeToUnitBox(norm);
  Augmenter a(o, 21);
  const auto r = a.sample(raw);
  ASSERT_EQ(r.rows(), norm.rows());
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  int zeroed = 0;
  for (Eigen::Index i = 0; i < r.rows(); ++i)
    if (r.row(i).isZero(0.0f) && !norm.row(i).isZero(0.0f)) {
      ++zeroed;
      xmin = std::min<double>(xmin, norm(i, 0));
      xmax = std::max<double>(xmax, norm(i, 0));
      ymin = std::min<double>(ymin, norm(i, 1));
      ymax = std::max<double>(ymax, norm(i, 1));
    }
  // Area fraction U(0.02, 0.33) of a uniform cloud, and every point inside the zeroed box's hull was zeroed.
  EXPECT_GT(zeroed, static_cast<int>(0.015 * r.rows()));
  EXPECT_LT(zeroed, static_cast<int>(0.36 * r.rows()));
  for (Eigen::Index i = 0; i < r.rows(); ++i)
    if (norm(i, 0) > xmin && norm(i, 0) < xmax && norm(i, 1) > ymin && norm(i, 1) < ymax)
      EXPECT_TRUE(r.row(i).isZero(0.0f)) << i;
}

TEST(TrainingAugmentation, SetFlipNegatesOneAxisForTheWholeBatch) {
  AugmentationOptions o;
  Augmenter a(o, 5);
  int flips_x = 0, flips_y = 0, none = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::vector<PointMatrix> batch = {randomCloud(10, 1, 0.5f), randomCloud(10, 2, 0.5f)};
    const auto orig = batch;
    a.batch(batch);
    const bool x = batch[0](0, 0) == -orig[0](0, 0), y = batch[0](0, 1) == -orig[0](0, 1);
    EXPECT_EQ(batch[1](3, 0) == -orig[1](3, 0), x);  // one draw for all clouds
    EXPECT_EQ(batch[1](3, 1) == -orig[1](3, 1), y);
    EXPECT_FALSE(x && y);
    flips_x += x;
    flips_y += y;
    none += !x && !y;
  }
  EXPECT_NEAR(flips_x, 100, 35);
  EXPECT_NEAR(flips_y, 100, 35);
  EXPECT_NEAR(none, 200, 45);
}

TEST(TrainingLrSchedule, StateDictHasSequentialLrLayoutAndRoundTrips) {
  LrSchedule s;  // warm-up 5, milestone 50
  const TempDir scratch;
  const std::string path = scratch / "sched.pkl";
  for (int epochs : {3, 60}) {
    pcl_hfl::io::saveTorchArchive(path, schedulerStateDict(s, epochs));
    const auto d = pcl_hfl::io::loadTorchArchive(path);
    EXPECT_EQ(d.toDict().find("last_epoch")->toInt(), epochs);
    EXPECT_EQ(d.toDict().find("_milestones")->toList().at(0).toInt(), 5);
    const auto& subs = d.toDict().find("_schedulers")->toList();
    ASSERT_EQ(subs.size(), 2u);
    const auto& warmup = subs[0].toDict();
    const auto& steps = subs[1].toDict();
    ASSERT_TRUE(warmup.find("lr_lambdas"));  // LambdaLR.load_state_dict pops it
    EXPECT_TRUE(warmup.find("lr_lambdas")->toList().at(0).isNone());
    EXPECT_EQ(steps.find("milestones")->toDict().find(int64_t(50))->toInt(), 1);
    EXPECT_DOUBLE_EQ(steps.find("gamma")->toDouble(), 0.1);
    const double last_lr = d.toDict().find("_last_lr")->toList().at(0).toDouble();
    if (epochs == 3) {  // still warming up: LambdaLR at last_epoch 3, factor 3/5
      EXPECT_EQ(warmup.find("last_epoch")->toInt(), 3);
      EXPECT_EQ(steps.find("last_epoch")->toInt(), -1);
      EXPECT_NEAR(last_lr, 8e-4 * 3 / 5, 1e-18);
    } else {  // MultiStepLR restarted at epoch 5 and passed its milestone 50
      EXPECT_EQ(warmup.find("last_epoch")->toInt(), 4);
      EXPECT_EQ(steps.find("last_epoch")->toInt(), 55);
      EXPECT_NEAR(last_lr, 8e-5, 1e-18);
    }
    EXPECT_DOUBLE_EQ(last_lr, s.at(epochs + 1));
  }
}

TEST(TrainingLrSchedule, MatchesTheOfficialCsWildPlacesTable) {
  LrSchedule s;  // 8e-4, warm-up 5, milestone 50
  EXPECT_DOUBLE_EQ(s.at(1), 8e-7);
  EXPECT_DOUBLE_EQ(s.at(2), 1.6e-4);
  EXPECT_DOUBLE_EQ(s.at(3), 3.2e-4);
  EXPECT_NEAR(s.at(5), 6.4e-4, 1e-18);
  EXPECT_DOUBLE_EQ(s.at(6), 8e-4);
  EXPECT_DOUBLE_EQ(s.at(55), 8e-4);
  EXPECT_NEAR(s.at(56), 8e-5, 1e-18);
  EXPECT_NEAR(s.at(100), 8e-5, 1e-18);
  LrSchedule two;
  two.base_lr = 1.0;
  two.warmup_epochs = 0;
  two.milestones = {2, 4};
  EXPECT_DOUBLE_EQ(two.at(1), 1.0);
  EXPECT_DOUBLE_EQ(two.at(3), 0.1);
  EXPECT_NEAR(two.at(5), 0.01, 1e-15);
}

namespace {

ManifestEntry entryAt(double x, const std::string& run = "") {
  ManifestEntry e;
  e.x = x;
  e.run = run;
  return e;
}

}  // namespace

TEST(TrainingValidationRanking, HandComputedCase) {
  // Four clouds on a line, 1-D descriptors: 0 and 1 are within 7 m, 2 is 20 m on, 3 far away.
  const std::vector<ManifestEntry> entries{entryAt(0), entryAt(5), entryAt(25), entryAt(200)};
  ValidationRankingOptions o;
  o.eval_distance = 7.0;
  // Cloud 0's descriptor is closest to 1's (a hit); cloud 1's closest is 2's (a miss, 0 comes second).
  const std::vector<float> db{0.0f, 1.0f, 1.4f, 9.0f};
  const auto r = rankValidation(db, db, 1, entries, o);
  EXPECT_EQ(r.num_queries, 4u);
  EXPECT_EQ(r.num_evaluated, 2u);  // only 0 and 1 have a true neighbour
  EXPECT_DOUBLE_EQ(r.ar1, 50.0);
  EXPECT_DOUBLE_EQ(r.ar5, 100.0);
  EXPECT_DOUBLE_EQ(r.mrr, 75.0);  // ranks 1 and 2
  // A random ranking: 0 has 1 positive among its 3 candidates, 1 has 1 of 3.
  EXPECT_DOUBLE_EQ(r.chance_ar1, 100.0 / 3.0);
  // With runs: if 0 and 1 share a run and same-run candidates are skipped, neither has a true neighbour left.
  std::vector<ManifestEntry> runs{entryAt(0, "a"), entryAt(5, "a"), entryAt(25, "b"), entryAt(200, "b")};
  o.skip_same_run = true;
  EXPECT_EQ(rankValidation(db, db, 1, runs, o).num_evaluated, 0u);
  EXPECT_THROW(rankValidation(db, std::vector<float>(3), 1, entries, o), InvalidInputError);
}

TEST(TrainingValidationRanking, AgreesWithTheEvaluationProtocol) {
  // The trainer's validation and pcl_hfl_eval share one ranking: validation with same-run candidates skipped is the
  // pooled protocol with skip_same_run, over more queries than one ranking block.
  const std::size_t n = 2500;
  const int dim = 16;
  std::mt19937_64 rng(21);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_real_distribution<double> u(0.0, 3000.0);
  std::vector<ManifestEntry> entries;
  io::DescriptorSet db, q;
  db.descriptor_size = q.descriptor_size = dim;
  std::vector<retrieval::PositionRecord> meta;
  std::vector<float> row(dim);
  for (std::size_t i = 0; i < n; ++i) {
    entries.push_back(entryAt(u(rng), i % 2 ? "a" : "b"));
    entries.back().y = u(rng) / 10.0;
    const std::string name = "c" + std::to_string(i);
    for (auto& v : row) v = g(rng);
    db.append(name, row.data());
    for (auto& v : row) v += 0.3f * g(rng);
    q.append(name, row.data());
    retrieval::PositionRecord r;
    r.name = name;
    r.position.x = entries.back().x;
    r.position.y = entries.back().y;
    r.run = entries.back().run;
    meta.push_back(r);
  }
  ValidationRankingOptions o;
  o.eval_distance = 30.0;
  o.skip_same_run = true;
  const auto v = rankValidation(q.data, db.data, dim, entries, o);
  ASSERT_GT(v.num_evaluated, 100u);
  evaluation::EvaluationOptions e;
  e.threshold = 30.0;
  e.pooled = true;
  e.skip_same_run = true;
  const auto report = evaluation::evaluatePlaceRecognition(db, q, meta, e);
  EXPECT_EQ(v.num_evaluated, report.average.num_evaluated);
  EXPECT_DOUBLE_EQ(v.ar1, report.average.recall_at_n[0]);
  EXPECT_DOUBLE_EQ(v.ar5, report.average.recall_at_n[4]);
  EXPECT_DOUBLE_EQ(v.mrr, report.average.mrr);
}
