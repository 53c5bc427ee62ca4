// SPDX-License-Identifier: BSD-3-Clause
// The official dataset pickles: the fixtures made with the official classes (../shared/fixtures/official_pickles),
// what Python's pickle reads back from our writers (test/dataset_pickle_check.py), hostile and malformed pickles,
// and the evaluation over pickle-given neighbours against the position protocol.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/official_pickles.h>
#include <pcl_hfl/evaluation/place_recognition_evaluation.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/pickle.h"
#include "test_support.h"

using namespace pcl_hfl;
using namespace pcl_hfl::datasets;
using pcl_hfl_test::TempDir;

namespace {

std::string raw(const char* bytes, std::size_t n) { return std::string(bytes, n); }
#define RAW(literal) raw(literal, sizeof(literal) - 1)

std::string fixture(const std::string& name) {
  return pcl_hfl_test::sharedDir() + "/fixtures/official_pickles/" + name;
}

struct Pose2 {
  double x, y;
};

std::vector<Pose2> kittiPositions(const std::string& path) {
  std::vector<Pose2> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    double v[12];
    for (double& x : v) ss >> x;
    if (ss) out.push_back({v[3], v[7]});
  }
  return out;
}

double distance(const Pose2& a, const Pose2& b) { return std::hypot(a.x - b.x, a.y - b.y); }

// Checks an evaluation fixture pair against the poses: split of the keyframes into runs, positions, and the true
// neighbours (every element of every other run within `threshold`).
void checkEvaluationFixture(const std::string& prefix, const std::string& data_dir, std::size_t first_run_size,
                            double threshold) {
  const auto poses = kittiPositions(pcl_hfl_test::sharedDir() + "/" + data_dir + "/optimized_poses.txt");
  const auto db = readEvaluationPickle(fixture(prefix + "_evaluation_database.pickle"));
  const auto qs = readEvaluationPickle(fixture(prefix + "_evaluation_query.pickle"));
  ASSERT_EQ(db.size(), 2u);
  ASSERT_EQ(qs.size(), 2u);
  EXPECT_EQ(db[0].size(), first_run_size);
  EXPECT_EQ(db[0].size() + db[1].size(), poses.size());
  for (std::size_t n = 0; n < 2; ++n) {
    ASSERT_EQ(qs[n].size(), db[n].size());
    for (std::size_t i = 0; i < qs[n].size(); ++i) {
      const std::size_t k = i + (n ? first_run_size : 0);
      char rel[64];
      std::snprintf(rel, sizeof rel, "/scans/%06zu.pcd", k);
      EXPECT_EQ(qs[n][i].query, data_dir + rel);
      EXPECT_EQ(db[n][i].query, qs[n][i].query);
      EXPECT_EQ(qs[n][i].easting, poses[k].x);
      EXPECT_EQ(qs[n][i].northing, poses[k].y);
      EXPECT_TRUE(db[n][i].true_neighbours.empty());
      ASSERT_EQ(qs[n][i].true_neighbours.size(), 1u);  // every other run, not its own
      const std::size_t m = 1 - n;
      std::vector<int> expected;
      for (std::size_t j = 0; j < db[m].size(); ++j)
        if (distance(poses[k], poses[j + (m ? first_run_size : 0)]) <= threshold) expected.push_back(static_cast<int>(j));
      EXPECT_EQ(qs[n][i].true_neighbours.at(static_cast<int>(m)), expected) << prefix << " query " << n << "/" << i;
    }
  }
}

void checkTrainingFixture(const std::string& prefix, const std::string& data_dir, double pos, double neg) {
  const std::string dir = pcl_hfl_test::sharedDir() + "/" + data_dir;
  const auto poses = kittiPositions(dir + "/optimized_poses.txt");
  std::vector<double> times;
  std::ifstream tin(dir + "/times.txt");
  for (double t; tin >> t;) times.push_back(t);
  const auto tuples = readTrainingPickle(fixture(prefix + "_training_queries_v2.pickle"));
  ASSERT_EQ(tuples.size(), poses.size());
  for (std::size_t i = 0; i < tuples.size(); ++i) {
    const auto& t = tuples[i];
    EXPECT_EQ(t.id, static_cast<std::int64_t>(i));
    EXPECT_NEAR(static_cast<double>(t.timestamp), times[i] * 1e6, 1.0);
    char rel[64];
    std::snprintf(rel, sizeof rel, "/scans/%06zu.pcd", i);
    EXPECT_EQ(t.rel_scan_filepath, data_dir + rel);
    EXPECT_EQ(t.easting, poses[i].x);
    EXPECT_EQ(t.northing, poses[i].y);
    std::vector<std::int64_t> positives, non_negatives;
    for (std::size_t j = 0; j < poses.size(); ++j) {
      const double d = distance(poses[i], poses[j]);
      if (j != i && d < pos) positives.push_back(static_cast<std::int64_t>(j));
      if (d < neg) non_negatives.push_back(static_cast<std::int64_t>(j));
    }
    EXPECT_EQ(t.positives, positives) << prefix << " tuple " << i;
    EXPECT_EQ(t.non_negatives, non_negatives) << prefix << " tuple " << i;
  }
}

TEST(OfficialPickles, ReadsTheEvaluationFixtures) {
  PCL_HFL_REQUIRE_SHARED("fixtures/official_pickles/hku_loop_evaluation_query.pickle");
  PCL_HFL_REQUIRE_SHARED("data/mulran_riverside02_part1");
  checkEvaluationFixture("hku_loop", "data/hku_livox_loop1", 254, 5.0);
  checkEvaluationFixture("riverside02", "data/mulran_riverside02_part1", 140, 12.0);
}

TEST(OfficialPickles, ReadsTheTrainingFixtures) {
  PCL_HFL_REQUIRE_SHARED("fixtures/official_pickles/hku_loop_training_queries_v2.pickle");
  PCL_HFL_REQUIRE_SHARED("data/mulran_riverside02_part1");
  checkTrainingFixture("hku_loop", "data/hku_livox_loop1", 3.0, 10.0);
  checkTrainingFixture("riverside02", "data/mulran_riverside02_part1", 15.0, 60.0);
}

TEST(OfficialPickles, FixturesRoundTripThroughOurWriters) {
  PCL_HFL_REQUIRE_SHARED("fixtures/official_pickles/riverside02_training_queries_v2.pickle");
  TempDir tmp;
  const auto tuples = readTrainingPickle(fixture("riverside02_training_queries_v2.pickle"));
  writeTrainingPickle(tmp / "t.pickle", tuples);
  const auto back = readTrainingPickle(tmp / "t.pickle");
  ASSERT_EQ(back.size(), tuples.size());
  for (std::size_t i = 0; i < back.size(); ++i) {
    EXPECT_EQ(back[i].timestamp, tuples[i].timestamp);
    EXPECT_EQ(back[i].rel_scan_filepath, tuples[i].rel_scan_filepath);
    EXPECT_EQ(back[i].positives, tuples[i].positives);
    EXPECT_EQ(back[i].non_negatives, tuples[i].non_negatives);
    EXPECT_EQ(back[i].northing, tuples[i].northing);
    EXPECT_EQ(back[i].easting, tuples[i].easting);
  }
  const auto sets = readEvaluationPickle(fixture("riverside02_evaluation_query.pickle"));
  writeEvaluationPickle(tmp / "q.pickle", sets);
  const auto sets_back = readEvaluationPickle(tmp / "q.pickle");
  ASSERT_EQ(sets_back.size(), sets.size());
  for (std::size_t n = 0; n < sets.size(); ++n)
    for (std::size_t i = 0; i < sets[n].size(); ++i) {
      EXPECT_EQ(sets_back[n][i].query, sets[n][i].query);
      EXPECT_EQ(sets_back[n][i].northing, sets[n][i].northing);
      EXPECT_EQ(sets_back[n][i].true_neighbours, sets[n][i].true_neighbours);
    }
}

// Three runs along a line, a cloud every 2 m; runs "b" and "c" revisit run "a" shifted by 0.7 m and 1 m.
std::vector<ManifestEntry> lineEntries(const std::string& dir) {
  std::vector<ManifestEntry> entries;
  const char* runs[] = {"a", "b", "c"};
  for (int r = 0; r < 3; ++r)
    for (int i = 0; i < 12; ++i) {
      ManifestEntry e;
      e.file = dir + "/" + runs[r] + "/" + std::to_string(i) + ".pcd";
      e.x = 2.0 * i + (r == 2 ? 1.0 : 0.0) + (r == 1 ? 0.7 : 0.0);
      e.y = 0.5 * r;
      e.run = runs[r];
      e.time = 1.6e9 + 10.0 * i + 0.25 * r;
      entries.push_back(e);
    }
  return entries;
}

nlohmann::json pythonLoad(const std::string& path) {
  int rc = -1;
  const std::string out = pcl_hfl_test::runCommand(
      "python3 '" + std::string(PCL_HFL_SOURCE_DIR) + "/test/dataset_pickle_check.py' '" + path + "' 2>&1", &rc);
  EXPECT_EQ(rc, 0) << out;
  if (rc != 0) return nlohmann::json();
  return nlohmann::json::parse(out);
}

TEST(OfficialPickles, PythonReadsWhatWeWrite) {
  if (!pcl_hfl_test::pythonAvailable()) GTEST_SKIP() << "python3 is absent: Python's pickle check cannot run";
  TempDir tmp;
  const auto entries = lineEntries(tmp.path());
  TupleOptions topt;
  topt.positive_distance = 3.0;
  topt.negative_distance = 9.0;
  const auto tuples = buildTuples(entries, topt);
  writeTrainingPickle(tmp / "train.pickle", trainingPickleFromManifest(entries, tuples, tmp.path()));
  const nlohmann::json t = pythonLoad(tmp / "train.pickle");
  ASSERT_EQ(t.at("kind"), "training");
  // The summary says whether numpy or the stand-in module read it (numpy is not required).
  std::cerr << "[ python ] training pickle read with " << t.at("numpy").get<std::string>() << "\n";
  ASSERT_EQ(t.at("tuples").size(), entries.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const auto& j = t.at("tuples")[i];
    EXPECT_EQ(j.at("id").get<int>(), static_cast<int>(i));
    EXPECT_EQ(j.at("timestamp").get<std::int64_t>(), std::llround(entries[i].time * 1e6));
    EXPECT_EQ(j.at("rel").get<std::string>(), entries[i].run + "/" + std::to_string(i % 12) + ".pcd");
    EXPECT_EQ(j.at("positives").get<std::vector<int>>(), tuples.positives[i]);
    EXPECT_EQ(j.at("non_negatives").get<std::vector<int>>(), tuples.non_negatives[i]);
    EXPECT_EQ(j.at("position").get<std::vector<double>>(), (std::vector<double>{entries[i].y, entries[i].x}));
  }

  std::vector<ManifestEntry> database(entries.begin(), entries.begin() + 24), queries(entries.begin() + 24, entries.end());
  std::vector<EvaluationSet> db_sets, q_sets;
  evaluationPicklesFromManifest(database, queries, 1.5, tmp.path(), &db_sets, &q_sets);
  ASSERT_EQ(db_sets.size(), 3u);
  EXPECT_EQ(db_sets[2].size(), 0u);
  EXPECT_EQ(q_sets[0].size(), 0u);
  // Query c/3 at (7, 1) has a/3 (6, 0) and a/4 (8, 0) within 1.5 m (1.41 m each), and b/3 (6.7, 0.5) (0.58 m).
  EXPECT_EQ(q_sets[2][3].true_neighbours.at(0), (std::vector<int>{3, 4}));
  EXPECT_EQ(q_sets[2][3].true_neighbours.at(1), (std::vector<int>{3}));
  EXPECT_EQ(q_sets[2][3].true_neighbours.count(2), 0u);
  writeEvaluationPickle(tmp / "db.pickle", db_sets);
  writeEvaluationPickle(tmp / "q.pickle", q_sets);
  const nlohmann::json q = pythonLoad(tmp / "q.pickle");
  ASSERT_EQ(q.at("sets").size(), 3u);
  const auto& e = q.at("sets")[2][3];
  EXPECT_EQ(e.at("query").get<std::string>(), "c/3.pcd");
  EXPECT_EQ(e.at("easting").get<double>(), 7.0);
  EXPECT_EQ(e.at("northing").get<double>(), 1.0);
  EXPECT_EQ(e.at("neighbours").at("0").get<std::vector<int>>(), (std::vector<int>{3, 4}));
  EXPECT_EQ(pythonLoad(tmp / "db.pickle").at("sets")[1].size(), 12u);
}

// What pcl_hfl_dataset pickles --from reads back: the manifest an evaluation pair was made from, positions to the
// bit, with the runs numbered as the pickles number their sets.
TEST(OfficialPickles, EvaluationPicklesReadBackIntoTheirManifest) {
  TempDir tmp;
  auto entries = lineEntries(tmp.path());
  for (auto& e : entries) {  // UTM-sized coordinates: every digit of a double must survive
    e.x += 332871.0 + 1.0 / 3.0;
    e.y += 5822054.0 + 0.1;
  }
  const std::vector<ManifestEntry> database(entries.begin(), entries.begin() + 24),
      queries(entries.begin() + 12, entries.end());
  std::vector<EvaluationSet> db_sets, q_sets;
  evaluationPicklesFromManifest(database, queries, 1.5, tmp.path(), &db_sets, &q_sets);
  writeEvaluationPickle(tmp / "db.pickle", db_sets);
  writeEvaluationPickle(tmp / "q.pickle", q_sets);

  const std::map<std::string, std::string> set_of_run = {{"a", "0"}, {"b", "1"}, {"c", "2"}};
  const auto check = [&](const std::vector<ManifestEntry>& made, const std::string& pickle) {
    const DatasetManifest back = manifestFromEvaluationPickle(readEvaluationPickle(pickle), tmp.path(), "test");
    ASSERT_EQ(back.entries.size(), made.size()) << pickle;
    for (std::size_t i = 0; i < made.size(); ++i) {
      const ManifestEntry& e = back.entries[i];
      EXPECT_EQ(e.file, made[i].file) << i;
      EXPECT_EQ(e.x, made[i].x) << i;
      EXPECT_EQ(e.y, made[i].y) << i;
      EXPECT_EQ(e.run, set_of_run.at(made[i].run)) << i;
      EXPECT_EQ(e.split, "test") << i;
      EXPECT_TRUE(std::isnan(e.time)) << i;  // evaluation pickles hold no times
      EXPECT_FALSE(e.has_z || e.has_orientation) << i;
    }
  };
  check(database, tmp / "db.pickle");
  check(queries, tmp / "q.pickle");
}

TEST(OfficialPickles, PicklePathsAreRelativeToTheRoot) {
  EXPECT_EQ(resolveDatasetPath("/data/set/", "a/../b/c.pcd"), "/data/set/b/c.pcd");
  EXPECT_EQ(resolveDatasetPath("", "a/./c.pcd"), "a/c.pcd");
  EXPECT_EQ(relativeToRoot("/data/set", "/data/set/x/y.pcd"), "x/y.pcd");
  EXPECT_THROW(relativeToRoot("/data/set", "/data/other/y.pcd"), InvalidInputError);
}

// --- hostile and malformed input ---------------------------------------------------------------------------

// GLOBAL module.name, one string argument, REDUCE: what `pickle.dumps` makes of a call.
std::string call(const std::string& module, const std::string& name, const std::string& arg) {
  std::string p = RAW("\x80\x02") + "c" + module + "\n" + name + "\n";
  p += 'X';
  for (int i = 0; i < 4; ++i) p += static_cast<char>((arg.size() >> (8 * i)) & 0xff);
  return p + arg + RAW("\x85R.");
}

void expectRefused(const std::string& pickle, const std::string& fragment, bool dataset = true) {
  try {
    if (dataset)
      io::unpickleDataset(pickle.data(), pickle.size(), "hostile");
    else
      io::unpickle(pickle.data(), pickle.size(), "hostile");
    ADD_FAILURE() << "accepted a pickle naming " << fragment;
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(OfficialPickles, HostileGlobalsAreRefusedByNameAndNothingRuns) {
  TempDir tmp;
  const std::string witness = tmp / "pwned";
  const std::string touch = "touch " + witness;
  expectRefused(call("os", "system", touch), "os.system");
  expectRefused(call("posix", "system", touch), "posix.system");
  expectRefused(call("subprocess", "Popen", touch), "subprocess.Popen");
  expectRefused(call("subprocess", "check_call", touch), "subprocess.check_call");
  expectRefused(call("builtins", "eval", "__import__('os').system('" + touch + "')"), "builtins.eval");
  expectRefused(call("builtins", "exec", "import os"), "builtins.exec");
  expectRefused(call("builtins", "getattr", "x"), "builtins.getattr");
  expectRefused(call("builtins", "__import__", "os"), "builtins.__import__");
  expectRefused(call("__builtin__", "eval", "1"), "__builtin__.eval");
  // Through STACK_GLOBAL (protocol 4), and a lookalike of a whitelisted name.
  expectRefused(RAW("\x80\x04\x8c\x02os\x8c\x06system\x93."), "os.system");
  expectRefused(call("numpy.core.numeric", "_frombuffer_", "x"), "numpy.core.numeric._frombuffer_");
  // (messages clip echoed names at 40 characters: "datasets.base_datasets.TrainingTuple.__i...")
  expectRefused(call("datasets.base_datasets", "TrainingTuple.__init__", "x"), "TrainingTuple.__i...");
  // Each profile refuses the other's globals.
  expectRefused(call("torch._utils", "_rebuild_tensor_v2", "x"), "torch._utils._rebuild_tensor_v2");
  expectRefused(call("collections", "OrderedDict", "x"), "collections.OrderedDict");
  expectRefused(call("numpy.core.numeric", "_frombuffer", "x"), "numpy.core.numeric._frombuffer", false);
  expectRefused(call("datasets.base_datasets", "TrainingTuple", "x"), "datasets.base_datasets.TrainingTuple", false);
  expectRefused(call("numpy", "dtype", "f8"), "numpy.dtype", false);
  EXPECT_FALSE(pcl_hfl_test::pathExists(witness));

  // The same through the file readers, which name the file.
  io::writeFileAtomically(tmp / "evil.pickle", call("os", "system", touch));
  try {
    readTrainingPickle(tmp / "evil.pickle");
    ADD_FAILURE() << "hostile training pickle accepted";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("evil.pickle"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("os.system"), std::string::npos) << e.what();
  }
  EXPECT_THROW(readEvaluationPickle(tmp / "evil.pickle"), FormatError);
  EXPECT_FALSE(pcl_hfl_test::pathExists(witness));
}

TEST(OfficialPickles, MalformedNumpyDataAndObjectsAreRefused) {
  // numpy.dtype('O', False, True): object arrays would need arbitrary constructors.
  expectRefused(RAW("\x80\x05\x8c\x05numpy\x8c\x05" "dtype\x93\x8c\x01O\x89\x88\x87R."), "unsupported type 'O'");
  // dtype f8 built big-endian, then a scalar of it.
  const std::string f8 = RAW("\x8c\x05numpy\x8c\x05" "dtype\x93\x8c\x02" "f8\x89\x88\x87R");
  const std::string scalar = RAW("\x8c\x15numpy.core.multiarray\x8c\x06scalar\x93");
  const std::string big = RAW("(K\x03\x8c\x01>NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb");
  expectRefused(RAW("\x80\x05") + scalar + f8 + big + RAW("C\x08\x00\x00\x00\x00\x00\x00\xf0?\x86R."), "big-endian");
  // A scalar with the wrong byte count, and an array whose shape does not match its bytes.
  const std::string little = RAW("(K\x03\x8c\x01<NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb");
  expectRefused(RAW("\x80\x05") + scalar + f8 + little + RAW("C\x04\x00\x00\x00\x00\x86R."), "scalar of 4 bytes");
  const std::string frombuffer = RAW("\x8c\x12numpy.core.numeric\x8c\x0b_frombuffer\x93");
  expectRefused(RAW("\x80\x05") + frombuffer + "(" + RAW("\x96\x08\x00\x00\x00\x00\x00\x00\x00") +
                    std::string(8, '\0') + f8 + little + RAW("K\x02\x85\x8c\x01" "Ct") + "R.",
                "2 elements over 8 bytes");
  // A structured dtype state (fields), NEWOBJ of a non-dataset class, BUILD on a plain dict.
  expectRefused(RAW("\x80\x05") + f8 + RAW("(K\x03\x8c\x01<N\x8c\x01" "a}J\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb."),
                "structured");
  expectRefused(RAW("\x80\x05") + f8 + RAW(")\x81."), "NEWOBJ");
  expectRefused(RAW("\x80\x05}}b."), "BUILD on a dict");
  // The right numbers give a value: 1.0 as a numpy float64 scalar.
  const std::string one = RAW("\x80\x05") + scalar + f8 + little + RAW("C\x08\x00\x00\x00\x00\x00\x00\xf0?\x86R.");
  EXPECT_EQ(io::unpickleDataset(one.data(), one.size(), "one").toDouble(), 1.0);
}

TEST(OfficialPickles, TruncatedOrForeignPicklesAreFormatErrors) {
  PCL_HFL_REQUIRE_SHARED("fixtures/official_pickles/riverside02_training_queries_v2.pickle");
  const std::string bytes = io::readFile(fixture("riverside02_training_queries_v2.pickle"));
  for (std::size_t n = 0; n < bytes.size(); n += 1009)
    EXPECT_THROW(io::unpickleDataset(bytes.data(), n, "cut"), FormatError) << n;
  // Each reader refuses the other layout, and a checkpoint reader refuses a dataset pickle.
  EXPECT_THROW(readEvaluationPickle(fixture("riverside02_training_queries_v2.pickle")), FormatError);
  EXPECT_THROW(readTrainingPickle(fixture("riverside02_evaluation_query.pickle")), FormatError);
  EXPECT_THROW(io::unpickle(bytes.data(), bytes.size(), "torch profile"), FormatError);
}

// --- evaluation over the pickles' neighbours ---------------------------------------------------------------

TEST(OfficialPickles, EvaluationOverPickleNeighboursMatchesThePositionProtocol) {
  TempDir tmp;
  const auto entries = lineEntries(tmp.path());
  std::vector<ManifestEntry> database(entries.begin(), entries.begin() + 24), queries(entries.begin() + 12, entries.end());
  // Descriptors: a noisy function of the position, so rankings are imperfect but meaningful.
  io::DescriptorSet db_desc, q_desc;
  db_desc.descriptor_size = q_desc.descriptor_size = 8;
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.4f);
  std::vector<retrieval::PositionRecord> meta;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const auto& e = entries[i];
    std::vector<float> v(8);
    for (int k = 0; k < 8; ++k) v[k] = std::sin(0.3f * static_cast<float>(e.x) * (k + 1)) + noise(rng);
    if (i < 24) db_desc.append(e.file, v.data());
    if (i >= 12) q_desc.append(e.file, v.data());
    retrieval::PositionRecord r;
    r.name = e.file;
    r.position.x = e.x;
    r.position.y = e.y;
    r.run = e.run;
    meta.push_back(r);
  }
  evaluation::EvaluationOptions opt;
  opt.threshold = 2.5;
  const auto by_position = evaluation::evaluatePlaceRecognition(db_desc, q_desc, meta, opt);

  std::vector<EvaluationSet> db_sets, q_sets;
  evaluationPicklesFromManifest(database, queries, opt.threshold, tmp.path(), &db_sets, &q_sets);
  writeEvaluationPickle(tmp / "db.pickle", db_sets);
  writeEvaluationPickle(tmp / "q.pickle", q_sets);
  evaluation::NeighbourSets loc;
  const auto db_read = readEvaluationPickle(tmp / "db.pickle"), q_read = readEvaluationPickle(tmp / "q.pickle");
  for (const auto& s : db_read) {
    loc.database.emplace_back();
    for (const auto& e : s) loc.database.back().push_back(resolveDatasetPath(tmp.path(), e.query));
  }
  for (const auto& s : q_read) {
    loc.queries.emplace_back();
    loc.true_neighbours.emplace_back();
    for (const auto& e : s) {
      loc.queries.back().push_back(resolveDatasetPath(tmp.path(), e.query));
      loc.true_neighbours.back().push_back(e.true_neighbours);
    }
  }
  const auto by_pickle = evaluation::evaluateWithNeighbours(db_desc, q_desc, {loc});
  // Position protocol pairs: database runs a, b (c has no database entry) x query runs b, c, minus (b, b).
  ASSERT_EQ(by_position.pairs.size(), 3u);
  ASSERT_EQ(by_pickle.pairs.size(), 3u);
  for (std::size_t p = 0; p < 3; ++p) {
    EXPECT_EQ(by_pickle.pairs[p].metrics.num_evaluated, by_position.pairs[p].metrics.num_evaluated);
    EXPECT_EQ(by_pickle.pairs[p].metrics.recall_at_n, by_position.pairs[p].metrics.recall_at_n);
    EXPECT_EQ(by_pickle.pairs[p].metrics.mrr, by_position.pairs[p].metrics.mrr);
  }
  EXPECT_GT(by_pickle.average.num_evaluated, 0u);
  EXPECT_EQ(by_pickle.average.recall_at_n, by_position.average.recall_at_n);
  EXPECT_EQ(by_pickle.average.recall_at_one_percent, by_position.average.recall_at_one_percent);

  // A query without the neighbour list of an evaluated pair, and a name without a descriptor, are errors.
  evaluation::NeighbourSets broken = loc;
  broken.true_neighbours[2][0].erase(0);
  EXPECT_THROW(evaluation::evaluateWithNeighbours(db_desc, q_desc, {broken}), InvalidInputError);
  broken = loc;
  broken.database[0][0] = "nowhere.pcd";
  EXPECT_THROW(evaluation::evaluateWithNeighbours(db_desc, q_desc, {broken}), InvalidInputError);
}

}  // namespace
