// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_dataset end to end on a synthetic forest (two ground drives and an aerial map): submaps, import, split,
// pickles (read back by Python's pickle), and pcl_hfl_eval on the official-layout pickles against the position
// protocol on the same descriptors; hostile pickles through the tools.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/official_pickles.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>

#include "synthetic_scenes.h"
#include "test_support.h"

using namespace pcl_hfl;
using namespace pcl_hfl::datasets;
using pcl_hfl_test::TempDir;
namespace fs = std::filesystem;

namespace {

const std::string kDataset = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_dataset";
const std::string kEval = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_eval";

int run(const std::string& cmd, std::string* output = nullptr) {
  int rc = -1;
  const std::string out = pcl_hfl_test::runCommand(cmd + " 2>&1", &rc);
  if (output) *output = out;
  return rc;
}

// Ground at z = 0 and 2 m poles on a 5 m grid with a seeded jitter: places differ, and CSF keeps the poles.
std::vector<Eigen::Vector3d> forest() {
  std::vector<Eigen::Vector3d> pts;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (double x = 0; x < 160; x += 1.0)
    for (double y = 0; y < 60; y += 1.0) pts.emplace_back(x, y, 0.0);
  for (double x = 2.5; x < 160; x += 5.0)
    for (double y = 2.5; y < 60; y += 5.0) {
      const double px = x + 2 * (u(rng) - 0.5), py = y + 2 * (u(rng) - 0.5), h = 2 + 6 * u(rng);
      for (int k = 0; k < 40; ++k) pts.emplace_back(px + 0.2 * std::cos(k), py + 0.2 * std::sin(k), 0.7 + h * k / 40.0);
    }
  return pts;
}

void writeDrive(const std::vector<Eigen::Vector3d>& world, const std::string& dir, double y, double yaw) {
  SequenceWriter w(dir, SequenceLayout::kSequence);
  for (int i = 0; i < 28; ++i) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    pose.translation() << 10.0 + 5.0 * i, y, 1.5;
    std::vector<float> xyz;
    for (const auto& p : world)
      if ((p - pose.translation()).head<2>().norm() < 35.0) {
        const Eigen::Vector3d q = pose.inverse() * p;
        xyz.insert(xyz.end(), {float(q.x()), float(q.y()), float(q.z())});
      }
    w.add(Eigen::Map<const PointMatrix>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3), pose, 100.0 + i);
  }
  w.finish();
}

std::string averageRow(const std::string& csv) {
  std::istringstream in(csv);
  for (std::string line; std::getline(in, line);)
    if (line.rfind("average,", 0) == 0) return line;
  return "";
}

TEST(DatasetTool, SubmapsSplitPicklesAndOfficialEvaluation) {
  TempDir tmp;
  const std::string root = tmp.path();
  const auto world = forest();
  writeDrive(world, tmp / "g1", 25.0, 0.0);
  writeDrive(world, tmp / "g2", 32.0, 3.0);  // the other way along the road, 7 m aside
  {
    std::ofstream out(tmp / "map.pcd");
    out << "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << world.size()
        << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << world.size() << "\nDATA binary\n";
    for (const auto& p : world) out.write(reinterpret_cast<const char*>(p.data()), 24);
  }
  std::string out;
  const std::string common = " --min-points 200 -q";
  for (const char* g : {"g1", "g2"})
    ASSERT_EQ(run(kDataset + " submaps ground " + tmp / g + " --every-metres 10 --window-frames 1 --output " +
                  tmp / (std::string("sub_") + g) + common, &out), 0) << out;
  ASSERT_EQ(run(kDataset + " submaps aerial --map " + tmp / "map.pcd" + " --tile-size 40 --spacing 10 --region box,0,0,160,60 --output " +
                tmp / "sub_aerial" + common, &out), 0) << out;
  const auto g1 = DatasetManifest::fromCsv(tmp / "sub_g1/submaps.csv");
  EXPECT_EQ(g1.entries.size(), 14u);  // one per 10 m of 135 m
  // --resume after a finished run rewrites nothing and lists the same submaps.
  const std::string listed = io::readFile(tmp / "sub_g1/submaps.csv");
  ASSERT_EQ(run(kDataset + " submaps ground " + tmp / "g1" + " --every-metres 10 --window-frames 1 --resume --output " +
                tmp / "sub_g1" + " --min-points 200", &out), 0) << out;
  EXPECT_NE(out.find("14 kept from an earlier run"), std::string::npos) << out;
  EXPECT_EQ(io::readFile(tmp / "sub_g1/submaps.csv"), listed);

  // import: the drive's manifest; a conversion to Wild-Places reads back.
  ASSERT_EQ(run(kDataset + " import sequence " + tmp / "g1" + " --manifest " + tmp / "g1.csv" + " --convert " +
                tmp / "g1_wp" + " --to wild-places", &out), 0) << out;
  EXPECT_EQ(DatasetManifest::fromCsv(tmp / "g1.csv").entries.size(), 28u);
  EXPECT_EQ(readSequence(tmp / "g1_wp", SequenceLayout::kWildPlaces).size(), 28u);

  // split: queries from the ground runs inside x in [60, 100]; the database is every aerial submap.
  ASSERT_EQ(run(kDataset + " split " + tmp / "sub_g1/submaps.csv " + tmp / "sub_g2/submaps.csv " +
                tmp / "sub_aerial/submaps.csv --database-runs aerial --database-whole-runs --test-region box,60,0,100,60" +
                " --buffer 30 --output-dir " + tmp / "split", &out), 0) << out;
  const auto train = DatasetManifest::fromCsv(tmp / "split/train.csv");
  const auto database = DatasetManifest::fromCsv(tmp / "split/database.csv");
  const auto queries = DatasetManifest::fromCsv(tmp / "split/queries.csv");
  EXPECT_EQ(database.entries.size(), DatasetManifest::fromCsv(tmp / "sub_aerial/submaps.csv").entries.size());
  for (const auto& q : queries.entries) EXPECT_TRUE(q.x >= 60 && q.x <= 100 && q.run != "aerial");
  for (const auto& t : train.entries) EXPECT_TRUE(t.x < 30 || t.x > 130) << t.x;
  // A test region no run meets: the full split refuses its empty test sets; --train-only writes train.csv alone.
  const std::string far = " --test-region box,5000,5000,5100,5100 --output-dir ";
  EXPECT_EQ(run(kDataset + " split " + tmp / "sub_g1/submaps.csv" + far + tmp / "far_full", &out), 1) << out;
  EXPECT_NE(out.find("empty"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(tmp / "far_full/train.csv"));  // nothing written before the refusal
  ASSERT_EQ(run(kDataset + " split --train-only " + tmp / "sub_g1/submaps.csv" + far + tmp / "far", &out), 0) << out;
  EXPECT_EQ(DatasetManifest::fromCsv(tmp / "far/train.csv").entries.size(),
            DatasetManifest::fromCsv(tmp / "sub_g1/submaps.csv").entries.size());
  EXPECT_FALSE(fs::exists(tmp / "far/queries.csv"));

  // pickles, and Python's pickle reads them.
  ASSERT_EQ(run(kDataset + " pickles --train " + tmp / "split/train.csv --database " + tmp / "split/database.csv" +
                " --queries " + tmp / "split/queries.csv --dataset-root " + root + " --prefix forest --eval-threshold 12" +
                " --pos-dist 10 --neg-dist 30 --output-dir " + tmp / "pk", &out), 0) << out;
  for (const char* f : {"forest_training_queries.pickle", "forest_evaluation_database.pickle", "forest_evaluation_query.pickle"}) {
    ASSERT_TRUE(fs::exists(tmp / ("pk/" + std::string(f)))) << f;
    if (pcl_hfl_test::pythonAvailable())
      EXPECT_EQ(run("python3 '" + std::string(PCL_HFL_SOURCE_DIR) + "/test/dataset_pickle_check.py' " + tmp / ("pk/" + std::string(f)) + " > /dev/null", &out), 0) << out;
  }
  ASSERT_EQ(run(kDataset + " pickles --from " + tmp / "pk/forest_training_queries.pickle --dataset-root " + root +
                " --manifest " + tmp / "back.csv", &out), 0) << out;
  const auto back = DatasetManifest::fromCsv(tmp / "back.csv");
  ASSERT_EQ(back.entries.size(), train.split("train").size());
  EXPECT_EQ(fs::path(back.entries[0].file).lexically_normal(), fs::path(train.split("train")[0].file).lexically_normal());
  ASSERT_EQ(run(kDataset + " pickles --from " + tmp / "pk/forest_evaluation_query.pickle --dataset-root " + root +
                " --manifest " + tmp / "back_queries.csv", &out), 0) << out;
  EXPECT_EQ(DatasetManifest::fromCsv(tmp / "back_queries.csv").entries.size(),
            DatasetManifest::fromCsv(tmp / "split/queries.csv").entries.size());

  // Descriptors (a noisy function of the position) named after the clouds, as pcl_hfl_describe names them.
  io::DescriptorSet db_desc, q_desc;
  db_desc.descriptor_size = q_desc.descriptor_size = 16;
  std::mt19937 rng(2);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::string meta = "name,x,y,run\n";
  const auto describe = [&](const ManifestEntry& e, io::DescriptorSet& set) {
    std::vector<float> v(16);
    for (int k = 0; k < 16; ++k) v[k] = std::sin(0.05f * float(e.x) * (k + 1)) + std::cos(0.07f * float(e.y) * (k + 1)) + noise(rng);
    set.append(e.file, v.data());
    meta += e.file + "," + std::to_string(e.x) + "," + std::to_string(e.y) + "," + e.run + "\n";
  };
  for (const auto& e : database.entries) describe(e, db_desc);
  for (const auto& e : queries.entries) describe(e, q_desc);
  io::writeDescriptorFile(tmp / "db.desc", db_desc);
  io::writeDescriptorFile(tmp / "q.desc", q_desc);
  io::writeFileAtomically(tmp / "meta.csv", meta);
  ASSERT_EQ(run(kEval + " --database " + tmp / "db.desc --queries " + tmp / "q.desc --metadata " + tmp / "meta.csv" +
                " --threshold 12 --csv " + tmp / "positions.csv", &out), 0) << out;
  ASSERT_EQ(run(kEval + " --database " + tmp / "db.desc " + tmp / "q.desc --official-database " + tmp / "pk/forest_evaluation_database.pickle" +
                " --official-queries " + tmp / "pk/forest_evaluation_query.pickle --dataset-root " + root + " --csv " +
                tmp / "official.csv", &out), 0) << out;
  // Same numbers over the same pairs (aerial x g1, aerial x g2): only the names of the runs differ.
  const std::string official = averageRow(io::readFile(tmp / "official.csv"));
  EXPECT_FALSE(official.empty());
  EXPECT_EQ(official, averageRow(io::readFile(tmp / "positions.csv")));
  EXPECT_EQ(official.find("nan"), std::string::npos) << official;

  // Relative spellings of the root and of the descriptor names match too.
  ASSERT_EQ(run("cd " + root + " && " + kEval + " --database db.desc q.desc --official-database pk/forest_evaluation_database.pickle" +
                " --official-queries pk/forest_evaluation_query.pickle --dataset-root ./ --csv official2.csv", &out), 0) << out;
  EXPECT_EQ(averageRow(io::readFile(tmp / "official2.csv")), official);
  // Without the root the paths do not resolve: a one-line error, exit 1; usage errors exit 2.
  EXPECT_EQ(run(kEval + " --database " + tmp / "db.desc --official-database " + tmp / "pk/forest_evaluation_database.pickle" +
                " --official-queries " + tmp / "pk/forest_evaluation_query.pickle", &out), 1) << out;
  EXPECT_NE(out.find("no descriptor is named after"), std::string::npos) << out;
  EXPECT_EQ(run(kEval + " --database " + tmp / "db.desc --official-database a b --official-queries c"), 2);
  EXPECT_EQ(run(kEval + " --database " + tmp / "db.desc --official-database a --official-queries b --threshold 3"), 2);
}

TEST(DatasetTool, HostilePicklesFailWithoutRunningAnything) {
  TempDir tmp;
  const std::string witness = tmp / "pwned";
  const std::string cmd = "touch " + witness;
  std::string pickle = std::string("\x80\x02", 2) + "cos\nsystem\nX";
  for (int i = 0; i < 4; ++i) pickle += static_cast<char>((cmd.size() >> (8 * i)) & 0xff);
  pickle += cmd + "\x85R.";
  io::writeFileAtomically(tmp / "evil_evaluation_database.pickle", pickle);
  io::DescriptorSet d;
  d.descriptor_size = 2;
  const float v[2] = {1, 0};
  d.append("x.pcd", v);
  io::writeDescriptorFile(tmp / "d.desc", d);
  std::string out;
  EXPECT_EQ(run(kEval + " --database " + tmp / "d.desc --official-database " + tmp / "evil_evaluation_database.pickle" +
                " --official-queries " + tmp / "evil_evaluation_database.pickle", &out), 1);
  EXPECT_NE(out.find("os.system"), std::string::npos) << out;
  EXPECT_EQ(run(kDataset + " pickles --from " + tmp / "evil_evaluation_database.pickle --dataset-root " + tmp.path() +
                " --manifest " + tmp / "m.csv", &out), 1);
  EXPECT_NE(out.find("os.system"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(witness));
  EXPECT_FALSE(fs::exists(tmp / "m.csv"));
}

TEST(DatasetTool, EveryCommandHasHelpAndBadUsageExitsTwo) {
  for (const char* c : {"", " submaps", " ground", " voxel", " import", " split", " pickles"})
    EXPECT_EQ(run(kDataset + c + " -h > /dev/null"), 0) << c;
  EXPECT_EQ(run(kDataset), 2);
  EXPECT_EQ(run(kDataset + " nonsense"), 2);
  EXPECT_EQ(run(kDataset + " submaps sideways x --output /tmp/nowhere"), 2);
  EXPECT_EQ(run(kDataset + " split a.csv"), 2);  // no output, no region
  EXPECT_EQ(run(kDataset + " import kitti"), 2);
}

// The benchmark script's forest ground sampling: CS-Wild-Places' one 2 s window every 2 s by default, denser
// (overlapping windows) for training with --forest-ground-rate, a bad rate refused before anything runs.
TEST(DatasetTool, SimBenchmarkScriptTakesTheForestGroundRate) {
  TempDir tmp;
  const std::string script = std::string(PCL_HFL_SOURCE_DIR) +
                             "/share/scripts/make_sim_benchmark.sh --dry-run --scale tiny --worlds forest:1,urban:1 ";
  std::string out;
  ASSERT_EQ(run(script + tmp / "a", &out), 0) << out;
  EXPECT_NE(out.find("--run forest_1_run_a --radius"), std::string::npos) << out;
  EXPECT_NE(out.find("runs/run_a --rate 0.5 --window 2 --run forest_1_run_a"), std::string::npos) << out;
  ASSERT_EQ(run(script + "--forest-ground-rate 1 " + tmp / "b", &out), 0) << out;
  EXPECT_NE(out.find("runs/run_a --rate 1 --window 2 --run forest_1_run_a"), std::string::npos) << out;
  EXPECT_EQ(out.find("--rate 0.5"), std::string::npos) << out;
  // The towns keep their sampling.
  EXPECT_NE(out.find("--every-metres 5 --window 1 --run urban_1_run_a"), std::string::npos) << out;
  for (const char* bad : {"0", "0.0", "-1", "fast", "1.2.3"})
    EXPECT_EQ(run(script + "--forest-ground-rate '" + bad + "' " + tmp / "c"), 2) << bad;
  EXPECT_FALSE(fs::exists(tmp / "c"));
}

TEST(DatasetTool, GroundAndVoxelCommandsReportPartialFailures) {
  TempDir tmp;
  std::vector<float> xyz;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) xyz.insert(xyz.end(), {0.25f * i, 0.25f * j, (i % 10 == 0 && j % 10 == 0) ? 3.0f : 0.0f});
  const PointMatrix m = Eigen::Map<const PointMatrix>(xyz.data(), 1600, 3);
  writeCloud(tmp / "a.pcd", m, CloudEncoding::kPcd);
  io::writeFileAtomically(tmp / "broken.pcd", "not a pcd");
  std::string out;
  EXPECT_EQ(run(kDataset + " voxel " + tmp / "a.pcd --leaf 1 --output-dir " + tmp / "v", &out), 0) << out;
  // x, y in 0..9.75 on a grid of 1 m voxels from -0.5: 11 x 11 ground voxels, and the 16 raised points at z = 3 in
  // voxels of their own.
  EXPECT_EQ(loadCloud(tmp / "v/a.pcd", CloudEncoding::kPcd).points.rows(), 11 * 11 + 16);
  EXPECT_EQ(run(kDataset + " ground " + tmp / "a.pcd " + tmp / "broken.pcd --output-dir " + tmp / "g", &out), 3) << out;
  EXPECT_NE(out.find("broken.pcd"), std::string::npos) << out;
  EXPECT_EQ(loadCloud(tmp / "g/a.pcd", CloudEncoding::kPcd).points.rows(), 16);  // the 16 raised points
}

TEST(DatasetTool, GroundRemovalGivesTheSameCloudsAtAnyThreadCount) {
  TempDir tmp;
  std::vector<std::string> names;
  std::string inputs;
  for (unsigned i = 0; i < 6; ++i) {  // clouds run in parallel, each cloth serially: outputs must not depend on it
    names.push_back("scene" + std::to_string(i) + ".pcd");
    pcl_hfl_test::writeScenePcd(tmp / names.back(), i, 3000);
    inputs += " " + tmp / names.back();
  }
  io::writeFileAtomically(tmp / "broken.pcd", "not a pcd");
  std::string out;
  EXPECT_EQ(run(kDataset + " ground" + inputs + " --threads 1 --output-dir " + tmp / "one", &out), 0) << out;
  EXPECT_EQ(run(kDataset + " ground" + inputs + " " + tmp / "broken.pcd --threads 2 --output-dir " + tmp / "two", &out), 3)
      << out;
  EXPECT_NE(out.find("broken.pcd"), std::string::npos) << out;
  for (const auto& n : names) {
    const auto a = io::readFile(tmp / ("one/" + n)), b = io::readFile(tmp / ("two/" + n));
    EXPECT_GT(a.size(), 200u) << n;
    EXPECT_EQ(a, b) << n;
  }
}

TEST(DatasetTool, TrainerTakesAnOfficialTrainingPickle) {
  const std::string trainer = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_train";
  if (!fs::exists(trainer)) GTEST_SKIP() << "pcl_hfl_train (model library) is not built";
  TempDir tmp;
  // Eight synthetic clouds 2 m apart written as an official pickle (positives within 3 m).
  std::vector<ManifestEntry> entries;
  for (int i = 0; i < 8; ++i) {
    ManifestEntry e;
    e.file = tmp / ("clouds/" + std::to_string(i) + ".pcd");
    e.x = 2.0 * i;
    e.time = 10.0 + i;
    fs::create_directories(tmp / "clouds");
    pcl_hfl_test::writeScenePcd(e.file, static_cast<unsigned>(i / 2), 600);
    entries.push_back(e);
  }
  TupleOptions t;
  t.positive_distance = 3.0;
  t.negative_distance = 6.0;
  writeTrainingPickle(tmp / "train.pickle", trainingPickleFromManifest(entries, buildTuples(entries, t), tmp.path()));
  io::writeFileAtomically(tmp / "tiny.cfg", std::string(pcl_hfl_test::tinyModelConfig()) + "[INFERENCE]\nnormalize_points=True\n");
  std::string out;
  ASSERT_EQ(run(trainer + " --official-train " + tmp / "train.pickle --dataset-root " + tmp.path() + " --model-config " +
                tmp / "tiny.cfg --random-weights --epochs 1 --batch-size 4 --batch-split-size 4 --val-every 0 --output-dir " +
                tmp / "run -q", &out), 0) << out;
  EXPECT_NE(out.find("8 clouds"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(tmp / "run/final.ckpt"));
  EXPECT_EQ(run(trainer + " --official-train " + tmp / "train.pickle --manifest x.csv --output-dir " + tmp / "run2"), 2);
}

}  // namespace
