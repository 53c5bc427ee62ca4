// SPDX-License-Identifier: BSD-3-Clause
// End to end through the built tools: describe -> index -> query, bad inputs, resume after SIGKILL, the batch script.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/retrieval/descriptor_index.h>

#include "synthetic_scenes.h"

extern char** environ;

namespace fs = std::filesystem;
using pcl_hfl_test::TempDir;

namespace {

const std::string kBin = PCL_HFL_BINARY_DIR;

std::string quote(const std::string& s) { return "'" + s + "'"; }

struct Result {
  int status = -1;
  std::string out, err;
  /** The non-empty stderr lines. */
  std::vector<std::string> errLines() const {
    std::vector<std::string> lines;
    std::istringstream in(err);
    for (std::string l; std::getline(in, l);)
      if (!l.empty()) lines.push_back(l);
    return lines;
  }
};

class PipelineTools : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* tool : {"pcl_hfl_describe", "pcl_hfl_index", "pcl_hfl_query", "pcl_hfl_eval"})
      if (!pcl_hfl_test::pathExists(kBin + "/" + tool))
        GTEST_SKIP() << kBin << "/" << tool << " is not built (PCL_HFL_BUILD_TOOLS=OFF, or build all targets first)";
    model_ = pcl_hfl_test::tinyModel(tmp_);
    model_args_ = "--threads 1 --normalize --model-config " + quote(model_.config_path) +
                  (model_.weights_path.empty() ? " --random-weights --seed 3" : " --weights " + quote(model_.weights_path));
    fs::create_directories(tmp_ / "clouds");
  }

  /** Runs a shell command line; stdout and stderr are captured. */
  Result run(const std::string& cmd) const {
    const std::string o = tmp_ / ".stdout", e = tmp_ / ".stderr";
    Result r;
    const int raw = std::system((cmd + " >" + quote(o) + " 2>" + quote(e)).c_str());
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = pcl_hfl::io::readFile(o);
    r.err = pcl_hfl::io::readFile(e);
    return r;
  }
  Result describe(const std::string& args) const { return run(kBin + "/pcl_hfl_describe -q " + model_args_ + " " + args); }

  std::vector<std::string> writeClouds(int n, const std::string& prefix = "c", int points = 400) const {
    std::vector<std::string> paths;
    for (int i = 0; i < n; ++i) {
      char name[64];
      std::snprintf(name, sizeof(name), "%s%02d.pcd", prefix.c_str(), i);
      paths.push_back(tmp_ / ("clouds/" + std::string(name)));
      pcl_hfl_test::writeScenePcd(paths.back(), static_cast<unsigned>(i), points);
    }
    return paths;
  }

  static std::string joined(const std::vector<std::string>& paths) {
    std::string s;
    for (const auto& p : paths) s += " " + quote(p);
    return s;
  }

  static std::map<std::string, std::vector<float>> byName(const pcl_hfl::io::DescriptorSet& set) {
    std::map<std::string, std::vector<float>> m;
    for (std::size_t i = 0; i < set.size(); ++i) m[set.names[i]] = std::vector<float>(set.row(i), set.row(i) + set.descriptor_size);
    return m;
  }

  TempDir tmp_;
  pcl_hfl_test::TinyModel model_;
  std::string model_args_;
};

TEST_F(PipelineTools, BadInputsGetOneLineEachAndNoOutput) {
  auto good = writeClouds(3);
  const std::string missing = tmp_ / "clouds/missing.pcd";
  const std::string corrupt = tmp_ / "clouds/corrupt.pcd";
  const std::string empty = tmp_ / "clouds/empty.pcd";  // every point is NaN: nothing left for the network
  std::ofstream(corrupt) << "VERSION .7\nFIELDS x y z\ngarbage\n";
  std::ofstream(empty) << "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                          "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\nnan nan nan\nnan 0 1\n";
  fs::create_directories(tmp_ / "out");
  const Result r = describe(joined(good) + joined({missing, corrupt, empty}) + " " + quote(tmp_ / "out"));
  EXPECT_EQ(r.status, 3) << r.err;
  std::vector<std::string> error_lines;
  for (const auto& l : r.errLines())
    if (l.find("error:") != std::string::npos) error_lines.push_back(l);
  ASSERT_EQ(error_lines.size(), 3u) << r.err;
  EXPECT_NE(error_lines[0].find("missing.pcd"), std::string::npos) << error_lines[0];
  EXPECT_NE(error_lines[1].find("corrupt.pcd"), std::string::npos) << error_lines[1];
  EXPECT_NE(error_lines[2].find("empty.pcd"), std::string::npos) << error_lines[2];
  // Exactly the good outputs, each a valid one-descriptor file named after its input.
  std::set<std::string> files;
  for (const auto& e : fs::directory_iterator(tmp_ / "out")) files.insert(e.path().filename().string());
  EXPECT_EQ(files, (std::set<std::string>{"c00.desc", "c01.desc", "c02.desc"}));
  for (int i = 0; i < 3; ++i) {
    const auto set = pcl_hfl::io::readDescriptorFile(tmp_ / ("out/c0" + std::to_string(i) + ".desc"));
    ASSERT_EQ(set.size(), 1u);
    EXPECT_EQ(set.names[0], good[i]);
    EXPECT_EQ(set.descriptor_size, 256);
  }
  // Only bad inputs: failure, and a single-file OUT is not created.
  const Result all_bad = describe(joined({missing, corrupt}) + " --combine " + quote(tmp_ / "bad.desc"));
  EXPECT_EQ(all_bad.status, 1) << all_bad.err;
  EXPECT_FALSE(fs::exists(tmp_ / "bad.desc"));
}

TEST_F(PipelineTools, ResumeSkipsValidOutputsAndRedoesBrokenOnes) {
  const auto clouds = writeClouds(3);
  fs::create_directories(tmp_ / "out");
  ASSERT_EQ(describe(joined(clouds) + " " + quote(tmp_ / "out")).status, 0);
  const std::string first = pcl_hfl::io::readFile(tmp_ / "out/c01.desc");
  Result r = describe("--resume" + joined(clouds) + " " + quote(tmp_ / "out"));
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.err.find("0 done, 3 skipped"), std::string::npos) << r.err;
  // A truncated output is not valid: it is described again, to the same bytes.
  std::ofstream(tmp_ / "out/c01.desc", std::ios::trunc) << first.substr(0, first.size() / 2);
  r = describe("--resume" + joined(clouds) + " " + quote(tmp_ / "out"));
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.err.find("1 done, 2 skipped"), std::string::npos) << r.err;
  EXPECT_EQ(pcl_hfl::io::readFile(tmp_ / "out/c01.desc"), first);
}

TEST_F(PipelineTools, YawSeedTurnsEachInputByItsOwnDraw) {
  const auto clouds = writeClouds(3);
  fs::create_directories(tmp_ / "plain");
  fs::create_directories(tmp_ / "a");
  fs::create_directories(tmp_ / "b");
  ASSERT_EQ(describe(joined(clouds) + " " + quote(tmp_ / "plain")).status, 0);
  ASSERT_EQ(describe("--yaw-seed 7" + joined(clouds) + " " + quote(tmp_ / "a")).status, 0);
  ASSERT_EQ(describe("--yaw-seed 7" + joined(clouds) + " " + quote(tmp_ / "b")).status, 0);
  for (const char* name : {"c00.desc", "c01.desc", "c02.desc"}) {
    const std::string turned = pcl_hfl::io::readFile(tmp_ / ("a/" + std::string(name)));
    EXPECT_EQ(turned, pcl_hfl::io::readFile(tmp_ / ("b/" + std::string(name)))) << name;  // seeded: the same yaws again
    EXPECT_NE(turned, pcl_hfl::io::readFile(tmp_ / ("plain/" + std::string(name)))) << name;
  }
  // The seed is not recorded in the outputs: resuming would keep descriptors of another seed silently, so it is refused.
  const Result resumed = describe("--resume --yaw-seed 7" + joined(clouds) + " " + quote(tmp_ / "a"));
  EXPECT_EQ(resumed.status, 2);
  EXPECT_NE(resumed.err.find("a yaw seed cannot be resumed"), std::string::npos) << resumed.err;
}

TEST_F(PipelineTools, CombinedRunKilledAndResumedEqualsACleanRun) {
  const auto clouds = writeClouds(40);
  std::ofstream(tmp_ / "list.txt") << [&] {
    std::string s;
    for (const auto& c : clouds) s += c + "\n";
    return s;
  }();
  const std::string combine = "--combine --list " + quote(tmp_ / "list.txt") + " ";
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(describe(combine + quote(tmp_ / "clean.desc")).status, 0);
  const double clean_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto clean = byName(pcl_hfl::io::readDescriptorFile(tmp_ / "clean.desc"));
  ASSERT_EQ(clean.size(), 40u);

  // SIGKILL part-way (sooner each time the run beat the kill).
  const std::string killed = tmp_ / "killed.desc";
  const std::string cmd = "exec " + kBin + "/pcl_hfl_describe -q " + model_args_ + " " + combine + quote(killed) +
                          " 2>/dev/null";
  bool was_killed = false;
  for (double fraction = 0.5; fraction > 0.05 && !was_killed; fraction /= 2) {
    const char* argv[] = {"/bin/sh", "-c", cmd.c_str(), nullptr};
    pid_t pid = 0;
    ASSERT_EQ(::posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ), 0);
    std::this_thread::sleep_for(std::chrono::duration<double>(clean_seconds * fraction));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    was_killed = WIFSIGNALED(status);
    if (!was_killed) fs::remove(killed);
  }
  EXPECT_TRUE(was_killed) << "every run finished before SIGKILL: the kill path went unchecked";
  // Only a complete, valid file or none; a temporary never looks like an output.
  std::vector<fs::path> left;
  for (const auto& e : fs::directory_iterator(tmp_.path())) left.push_back(e.path());
  for (const auto& path : left) {
    const std::string name = path.filename().string();
    if (name.rfind("killed.desc", 0) != 0) continue;
    if (name == "killed.desc") {
      const auto partial = byName(pcl_hfl::io::readDescriptorFile(killed));
      for (const auto& kv : partial) EXPECT_EQ(kv.second, clean.at(kv.first)) << kv.first;
    } else {
      EXPECT_NE(name.find(".tmp."), std::string::npos) << name;
      fs::remove(path);  // what batch_index.sh does with stale temporaries
    }
  }
  ASSERT_EQ(describe("--resume " + combine + quote(killed)).status, 0);
  EXPECT_EQ(byName(pcl_hfl::io::readDescriptorFile(killed)), clean);

  // A combined file holding a part of the run (as a 30 s flush leaves it) is completed by --resume.
  const std::string part = tmp_ / "part.desc";
  ASSERT_EQ(describe(joined(std::vector<std::string>(clouds.begin(), clouds.begin() + 15)) + " --combine " + quote(part)).status, 0);
  const Result r = describe("--resume " + combine + quote(part));
  ASSERT_EQ(r.status, 0);
  EXPECT_NE(r.err.find("25 done, 15 skipped"), std::string::npos) << r.err;
  const auto resumed = pcl_hfl::io::readDescriptorFile(part);
  EXPECT_EQ(resumed.names, pcl_hfl::io::readDescriptorFile(tmp_ / "clean.desc").names);  // input order kept
  EXPECT_EQ(byName(resumed), clean);
}

TEST_F(PipelineTools, WrongWeightsNameTheKey) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-oxford/weights.pth");
  const auto clouds = writeClouds(1);
  const Result r = run(kBin + "/pcl_hfl_describe -q --normalize --model-config " + quote(model_.config_path) +
                       " --weights " + quote(pcl_hfl_test::sharedDir() + "/fixtures/hotformerloc/tiny-oxford/weights.pth") +
                       " " + quote(clouds[0]) + " " + quote(tmp_ / "x.desc"));
  EXPECT_EQ(r.status, 1);
  ASSERT_EQ(r.errLines().size(), 1u) << r.err;
  EXPECT_NE(r.err.find("key 'backbone."), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "x.desc"));
}

TEST_F(PipelineTools, IndexRefusesTruncatedAndMismatchedDescriptors) {
  const auto clouds = writeClouds(2);
  ASSERT_EQ(describe(joined(clouds) + " --combine " + quote(tmp_ / "db.desc")).status, 0);
  const std::string index = kBin + "/pcl_hfl_index -o " + quote(tmp_ / "map.hfli");
  ASSERT_EQ(run(index + " " + quote(tmp_ / "db.desc")).status, 0);

  const std::string bytes = pcl_hfl::io::readFile(tmp_ / "db.desc");
  pcl_hfl::io::writeFileAtomically(tmp_ / "cut.desc", bytes.substr(0, bytes.size() - 100));
  Result r = run(index + " " + quote(tmp_ / "cut.desc"));
  EXPECT_EQ(r.status, 1);
  ASSERT_EQ(r.errLines().size(), 1u) << r.err;
  EXPECT_NE(r.err.find("cut.desc"), std::string::npos) << r.err;

  // Another model (other random weights) and another dimension, appended to the map of the first.
  const Result other = run(kBin + "/pcl_hfl_describe -q --threads 1 --normalize --random-weights --seed 77 "
                           "--model-config " + quote(model_.config_path) + " " + quote(clouds[0]) + " " +
                           quote(tmp_ / "other.desc"));
  ASSERT_EQ(other.status, 0) << other.err;
  auto small = pcl_hfl::io::readDescriptorFile(tmp_ / "db.desc");
  small.descriptor_size = 128;
  small.data.resize(small.size() * 128);
  pcl_hfl::io::writeDescriptorFile(tmp_ / "small.desc", small);
  for (const std::string f : {"other.desc", "small.desc"}) {
    r = run(kBin + "/pcl_hfl_index --base " + quote(tmp_ / "map.hfli") + " -o " + quote(tmp_ / "map2.hfli") + " " +
            quote(tmp_ / f));
    EXPECT_EQ(r.status, 1) << f;
    ASSERT_EQ(r.errLines().size(), 1u) << r.err;
    EXPECT_NE(r.err.find(f), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(f == "other.desc" ? "model mismatch" : "dimension mismatch"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(tmp_ / "map2.hfli"));
  }
}

TEST_F(PipelineTools, UnknownFlagsAreUsageErrors) {
  for (const char* tool : {"pcl_hfl_describe", "pcl_hfl_index", "pcl_hfl_query", "pcl_hfl_eval"}) {
    const Result r = run(kBin + "/" + tool + " --no-such-flag x");
    EXPECT_EQ(r.status, 2) << tool;
    ASSERT_EQ(r.errLines().size(), 1u) << tool << ": " << r.err;
    EXPECT_NE(r.err.find("--no-such-flag"), std::string::npos) << r.err;
  }
}

TEST_F(PipelineTools, CropRadiusChangesTheDescriptorAndTheRecordedIdentity) {
  const auto clouds = writeClouds(1);
  const auto pts = pcl_hfl::io::loadPointsPCD(clouds[0]).points;
  std::vector<float> radii;
  for (Eigen::Index i = 0; i < pts.rows(); ++i) radii.push_back(std::hypot(pts(i, 0), pts(i, 1)));
  std::sort(radii.begin(), radii.end());
  const std::string half = std::to_string(radii[radii.size() / 2]);  // keeps about half of the points
  ASSERT_EQ(describe(quote(clouds[0]) + " " + quote(tmp_ / "all.desc")).status, 0);
  const Result r = describe("--crop-radius " + half + " " + quote(clouds[0]) + " " + quote(tmp_ / "crop.desc"));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto all = pcl_hfl::io::readDescriptorFile(tmp_ / "all.desc");
  const auto crop = pcl_hfl::io::readDescriptorFile(tmp_ / "crop.desc");
  EXPECT_EQ(all.model.preprocessing.find("crop"), std::string::npos) << all.model.preprocessing;
  EXPECT_NE(crop.model.preprocessing.find(";crop="), std::string::npos) << crop.model.preprocessing;
  EXPECT_NE(std::vector<float>(all.row(0), all.row(0) + 256), std::vector<float>(crop.row(0), crop.row(0) + 256));
  // Another preprocessing is another model: indexes refuse to mix them.
  EXPECT_EQ(run(kBin + "/pcl_hfl_index -o " + quote(tmp_ / "mix.hfli") + " " + quote(tmp_ / "all.desc") + " " +
                quote(tmp_ / "crop.desc")).status, 1);
  EXPECT_EQ(describe("--crop-radius -2 " + quote(clouds[0]) + " " + quote(tmp_ / "neg.desc")).status, 2);
  const Result none = describe("--crop-radius 0.000001 " + quote(clouds[0]) + " " + quote(tmp_ / "none.desc"));
  EXPECT_EQ(none.status, 1);
  EXPECT_NE(none.err.find("crop radius"), std::string::npos) << none.err;
  EXPECT_FALSE(pcl_hfl_test::pathExists(tmp_ / "none.desc"));
  // About the sensor instead of the bbox centre: another descriptor, another recorded preprocessing.
  const Result sensor = describe("--crop-radius " + half + " --normalize-centre sensor " + quote(clouds[0]) + " " +
                                 quote(tmp_ / "sensor.desc"));
  ASSERT_EQ(sensor.status, 0) << sensor.err;
  const auto about_sensor = pcl_hfl::io::readDescriptorFile(tmp_ / "sensor.desc");
  EXPECT_EQ(about_sensor.model.preprocessing.rfind("normalise=sensor;", 0), 0u) << about_sensor.model.preprocessing;
  EXPECT_EQ(crop.model.preprocessing.rfind("normalise=bbox;", 0), 0u) << crop.model.preprocessing;
  EXPECT_NE(std::vector<float>(crop.row(0), crop.row(0) + 256),
            std::vector<float>(about_sensor.row(0), about_sensor.row(0) + 256));
  EXPECT_EQ(sensor.err.find("warning"), std::string::npos) << sensor.err;
  // A crop far wider than the cloud shrinks it to a speck of the cube: described, with a warning naming the file.
  const Result speck = describe("--crop-radius 1000000 --normalize-centre sensor " + quote(clouds[0]) + " " +
                                quote(tmp_ / "speck.desc"));
  ASSERT_EQ(speck.status, 0) << speck.err;
  EXPECT_NE(speck.err.find("warning: " + clouds[0] + ": the prepared points span only"), std::string::npos)
      << speck.err;
  const Result no_disc = describe("--crop-radius 0 --normalize-centre sensor " + quote(clouds[0]) + " " +
                                  quote(tmp_ / "nodisc.desc"));
  EXPECT_NE(no_disc.status, 0);
  EXPECT_NE(no_disc.err.find("normalize_centre"), std::string::npos) << no_disc.err;
  EXPECT_FALSE(pcl_hfl_test::pathExists(tmp_ / "nodisc.desc"));
  EXPECT_EQ(describe("--normalize-centre mean " + quote(clouds[0]) + " " + quote(tmp_ / "mean.desc")).status, 2);
}

TEST_F(PipelineTools, YawAlignmentMakesTurnedQueriesDescribeAlikeAndIsRecorded) {
  // --yaw-seed turns each input cloud by a random yaw before describing it: a config's yaw_alignment undoes it.
  const auto clouds = writeClouds(2);
  std::ofstream(tmp_ / "aligned.cfg") << pcl_hfl_test::tinyModelConfig() << "yaw_alignment=centroid\n";
  const auto cosine = [](const pcl_hfl::io::DescriptorSet& a, const pcl_hfl::io::DescriptorSet& b, std::size_t i) {
    double dot = 0;
    for (std::size_t k = 0; k < a.descriptor_size; ++k) dot += double(a.row(i)[k]) * b.row(i)[k];
    return dot;  // descriptors are L2-normalized
  };
  for (const std::string cfg : {std::string(tmp_ / "aligned.cfg"), model_.config_path}) {
    const std::string model = "--threads 1 --normalize --random-weights --seed 3 --model-config " + quote(cfg);
    const std::string as_recorded = tmp_ / "recorded.desc", turned = tmp_ / "turned.desc";
    ASSERT_EQ(run(kBin + "/pcl_hfl_describe -q --combine " + model + joined(clouds) + " " + quote(as_recorded)).status, 0);
    const Result r = run(kBin + "/pcl_hfl_describe -q --combine --yaw-seed 5 " + model + joined(clouds) + " " + quote(turned));
    ASSERT_EQ(r.status, 0) << r.err;
    const auto a = pcl_hfl::io::readDescriptorFile(as_recorded), b = pcl_hfl::io::readDescriptorFile(turned);
    ASSERT_EQ(a.size(), 2u);
    const bool aligned = cfg != model_.config_path;
    EXPECT_EQ(a.model.preprocessing.find(";yaw=centroid") != std::string::npos, aligned) << a.model.preprocessing;
    for (std::size_t i = 0; i < 2; ++i) {
      if (aligned) EXPECT_GT(cosine(a, b, i), 0.9999) << i;
      else EXPECT_LT(cosine(a, b, i), 0.9999) << i;  // the network alone is not yaw-invariant
    }
  }
}

TEST_F(PipelineTools, QueryStraightFromPcdMatchesTheDescriptorQuery) {
  const auto clouds = writeClouds(4);
  fs::create_directories(tmp_ / "desc");
  ASSERT_EQ(describe(joined(clouds) + " " + quote(tmp_ / "desc")).status, 0);
  std::ofstream(tmp_ / "pos.csv") << "name,x,y\n" << clouds[2] << ",10.5,-4\n";
  std::string descs;
  for (int i = 0; i < 4; ++i) descs += " " + quote(tmp_ / ("desc/c0" + std::to_string(i) + ".desc"));
  ASSERT_EQ(run(kBin + "/pcl_hfl_index -o " + quote(tmp_ / "map.hfli") + " --positions " + quote(tmp_ / "pos.csv") + descs).status, 0);
  const std::string query = kBin + "/pcl_hfl_query -i " + quote(tmp_ / "map.hfli") + " -k 4 ";

  const Result from_desc = run(query + quote(tmp_ / "desc/c02.desc"));
  const Result from_pcd = run(query + model_args_ + " " + quote(clouds[2]));
  ASSERT_EQ(from_desc.status, 0) << from_desc.err;
  ASSERT_EQ(from_pcd.status, 0) << from_pcd.err;
  EXPECT_EQ(from_pcd.out, from_desc.out);  // the same pipeline, the same threads: the same descriptor
  std::istringstream rows(from_pcd.out);
  std::string header, first;
  std::getline(rows, header);
  std::getline(rows, first);
  EXPECT_EQ(header, "query\trank\tname\tdistance\tx\ty\tz");
  EXPECT_EQ(first.rfind(clouds[2] + "\t1\t" + clouds[2] + "\t", 0), 0u) << first;
  EXPECT_NE(first.find("\t10.5\t-4\t"), std::string::npos) << first;
  const Result json = run(query + "--format json " + model_args_ + " " + quote(clouds[2]));
  ASSERT_EQ(json.status, 0);
  EXPECT_NE(json.out.find("\"position\""), std::string::npos) << json.out;

  // Another model than the index's: one line, exit 1. No model flags: the default model, here not installed.
  const Result mismatch = run(query + "--threads 1 --normalize --random-weights --seed 77 --model-config " +
                              quote(model_.config_path) + " " + quote(clouds[2]));
  EXPECT_EQ(mismatch.status, 1);
  ASSERT_EQ(mismatch.errLines().size(), 1u) << mismatch.err;
  EXPECT_NE(mismatch.err.find("model mismatch"), std::string::npos) << mismatch.err;
  const Result no_default = run("PCL_HFL_DEFAULT_MODEL=" + quote(tmp_ / "none.cfg") + " " + query + quote(clouds[2]));
  EXPECT_EQ(no_default.status, 1);
  EXPECT_NE(no_default.err.find("none.cfg"), std::string::npos) << no_default.err;
  const Result missing = run(query + model_args_ + " " + quote(tmp_ / "nothere.pcd"));
  EXPECT_EQ(missing.status, 1);
  EXPECT_NE(missing.err.find("nothere.pcd"), std::string::npos) << missing.err;
}

TEST_F(PipelineTools, BatchScriptDescribesATreeAndIsResumable) {
  const std::string tree = tmp_ / "tree";
  for (const char* d : {"run1", "run1/part", "run2"}) fs::create_directories(tree + "/" + d);
  const char* rel[] = {"run1/a.pcd", "run1/b.pcd", "run1/part/c.pcd", "run2/a.pcd", "top.pcd"};
  for (unsigned i = 0; i < 5; ++i) pcl_hfl_test::writeScenePcd(tree + "/" + rel[i], i, 300);
  std::ofstream(tmp_ / "pos.csv") << "name,x,y\nrun1/a.pcd,1,2\nrun2/a.pcd,3,4\n";
  const std::string script = std::string(PCL_HFL_SOURCE_DIR) + "/share/scripts/batch_index.sh --bin " + quote(kBin) +
                             " -P 2 --chunk 2 --positions " + quote(tmp_ / "pos.csv") + " " + quote(tree) + " " +
                             quote(tmp_ / "map") + " -- " + model_args_;
  Result r = run(script);
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* f : {"run1/a.desc", "run1/b.desc", "run1/part/c.desc", "run2/a.desc", "top.desc"})
    EXPECT_TRUE(fs::exists(tmp_ / ("map/desc/" + std::string(f)))) << f;
  auto index = pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "map/map.hfli");
  ASSERT_EQ(index.size(), 5u);
  const auto a = index.find("run2/a.pcd");  // names are the paths relative to the tree
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(index.getPosition(*a)->x, 3.0);
  // The same cloud through pcl_hfl_describe alone gives the same descriptor.
  ASSERT_EQ(run("cd " + quote(tree) + " && " + kBin + "/pcl_hfl_describe -q " + model_args_ + " run2/a.pcd " +
                quote(tmp_ / "one.desc")).status, 0);
  const auto one = pcl_hfl::io::readDescriptorFile(tmp_ / "one.desc");
  EXPECT_EQ(std::vector<float>(one.row(0), one.row(0) + 256),
            std::vector<float>(index.getDescriptor(*a), index.getDescriptor(*a) + 256));

  // A second run keeps every output; a new corrupt file makes it partial (exit 3) with the rest indexed.
  const auto before = fs::last_write_time(tmp_ / "map/desc/run1/b.desc");
  std::ofstream(tree + "/run2/bad.pcd") << "not a pcd\n";
  std::ofstream(tmp_ / "map/desc/run1/b.desc.tmp.999.0") << "half";  // a killed run's temporary
  r = run(script);
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_EQ(fs::last_write_time(tmp_ / "map/desc/run1/b.desc"), before);
  EXPECT_FALSE(fs::exists(tmp_ / "map/desc/run1/b.desc.tmp.999.0"));
  const std::string log = pcl_hfl::io::readFile(tmp_ / "map/describe.log");
  EXPECT_NE(log.find("run2/bad.pcd"), std::string::npos) << log;
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 1) << log;
  EXPECT_EQ(pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "map/map.hfli").size(), 5u);

  // Symlinked directories are followed (find -L), and progress is printed while stderr is a file.
  fs::create_directories(tmp_ / "elsewhere");
  pcl_hfl_test::writeScenePcd(tmp_ / "elsewhere/far.pcd", 9, 300);
  fs::create_directory_symlink(tmp_ / "elsewhere", tree + "/linked");
  fs::remove(tree + "/run2/bad.pcd");
  r = run("PCL_HFL_PROGRESS_SECONDS=0.2 " + script);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(tmp_ / "map/desc/linked/far.desc"));
  EXPECT_EQ(pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "map/map.hfli").size(), 6u);
  // At least the last progress line, once every chunk is done: "progress N/N chunks described".
  const auto at = r.err.rfind("progress ");
  ASSERT_NE(at, std::string::npos) << r.err;
  const std::string counts = r.err.substr(at + 9, r.err.find(' ', at + 9) - at - 9);
  EXPECT_EQ(counts.substr(0, counts.find('/')), counts.substr(counts.find('/') + 1)) << r.err;

  const std::string bare = std::string(PCL_HFL_SOURCE_DIR) + "/share/scripts/batch_index.sh ";
  EXPECT_EQ(run(bare + "--bogus").status, 2);
  EXPECT_EQ(run(bare + "--mode fastest " + quote(tree) + " " + quote(tmp_ / "m2") + " -- " + model_args_).status, 2);
  EXPECT_EQ(run(bare + quote(tree) + " " + quote(tmp_ / "m2")).status, 2);  // no MODEL_OPTIONS
  EXPECT_EQ(run(bare + "--help").status, 0);
  r = run(bare + "--bin " + quote(kBin) + " " + quote(tmp_ / "nowhere") + " " + quote(tmp_ / "m2") + " -- " + model_args_);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("nowhere"), std::string::npos) << r.err;
}

TEST_F(PipelineTools, ShardsRunThroughGnuParallelMergeIntoTheSingleRunIndex) {
  const std::string tree = tmp_ / "tree";
  for (const char* d : {"run1", "run2"}) fs::create_directories(tree + "/" + d);
  const char* rel[] = {"run1/a.pcd", "run1/b.pcd", "run1/c.pcd", "run2/a.pcd", "run2/b.pcd", "top.pcd", "zz.pcd"};
  for (unsigned i = 0; i < 7; ++i) pcl_hfl_test::writeScenePcd(tree + "/" + rel[i], 20 + i, 300);
  std::ofstream(tmp_ / "pos.csv") << "name,x,y\nrun1/c.pcd,1,2\nrun2/b.pcd,3,4\nzz.pcd,5,6\n";
  const std::string script = std::string(PCL_HFL_SOURCE_DIR) + "/share/scripts/batch_index.sh --bin " + quote(kBin) +
                             " -P 1 --positions " + quote(tmp_ / "pos.csv");
  Result r = run(script + " " + quote(tree) + " " + quote(tmp_ / "single") + " -- " + model_args_);
  ASSERT_EQ(r.status, 0) << r.err;
  // Three shards through GNU parallel, as on three machines (docs/retrieval.md), then merged in shard order.
  r = run("parallel --will-cite -j 3 " + script + " --shard {}/3 " + quote(tree) + " " + quote(tmp_ / "shard-{}") +
          " -- " + model_args_ + " ::: 1 2 3");
  ASSERT_EQ(r.status, 0) << r.err;
  std::size_t sizes = 0;
  for (int i = 1; i <= 3; ++i)
    sizes += pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / ("shard-" + std::to_string(i) + "/map.hfli")).size();
  EXPECT_EQ(sizes, 7u);
  r = run(kBin + "/pcl_hfl_index --merge -o " + quote(tmp_ / "merged.hfli") + " " + quote(tmp_ / "shard-1/map.hfli") +
          " " + quote(tmp_ / "shard-2/map.hfli") + " " + quote(tmp_ / "shard-3/map.hfli"));
  ASSERT_EQ(r.status, 0) << r.err;
  // Rows, names, their order and the positions: the very bytes of the single run's index.
  const auto single = pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "single/map.hfli");
  const auto merged = pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "merged.hfli");
  ASSERT_EQ(merged.size(), 7u);
  for (std::size_t i = 0; i < 7; ++i) EXPECT_EQ(merged.getName(i), single.getName(i)) << i;
  EXPECT_EQ(merged.getPosition(*merged.find("zz.pcd"))->x, 5.0);
  EXPECT_TRUE(pcl_hfl::io::readFile(tmp_ / "merged.hfli") == pcl_hfl::io::readFile(tmp_ / "single/map.hfli"));
  // Merging chooses the mode; a shard twice is refused (its names again), as is a bad shard spec.
  r = run(kBin + "/pcl_hfl_index --merge --mode int8 -o " + quote(tmp_ / "int8.hfli") + " " +
          quote(tmp_ / "shard-1/map.hfli") + " " + quote(tmp_ / "shard-2/map.hfli"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(pcl_hfl::retrieval::DescriptorIndex::load(tmp_ / "int8.hfli").getParams().mode,
            pcl_hfl::retrieval::SearchMode::kInt8);
  r = run(kBin + "/pcl_hfl_index --merge -o " + quote(tmp_ / "twice.hfli") + " " + quote(tmp_ / "shard-1/map.hfli") +
          " " + quote(tmp_ / "shard-1/map.hfli"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("duplicate descriptor name"), std::string::npos) << r.err;
  for (const char* bad : {"0/3", "4/3", "2", "a/b"})
    EXPECT_EQ(run(script + " --shard " + bad + " " + quote(tree) + " " + quote(tmp_ / "bad") + " -- " + model_args_).status, 2)
        << bad;
  r = run(script + " --shard 1/8 " + quote(tree) + " " + quote(tmp_ / "empty") + " -- " + model_args_);
  EXPECT_EQ(r.status, 1);  // 7 clouds in 8 shards: the first one is empty
}

TEST_F(PipelineTools, CombinedResumeRefusesAnotherModel) {
  // A database of seed-1 descriptors must not receive a seed-9 one (it used to: exit 0, header still seed 1).
  const auto clouds = writeClouds(3);
  const std::string list = tmp_ / "two.list";
  std::ofstream(list) << clouds[0] << "\n" << clouds[1] << "\n";
  const std::string base = kBin + "/pcl_hfl_describe -q --threads 1 --normalize --model-config " +
                           quote(model_.config_path) + " --random-weights --combine ";
  ASSERT_EQ(run(base + "--seed 1 --list " + quote(list) + " " + quote(tmp_ / "two.desc")).status, 0);
  std::ofstream(list, std::ios::app) << clouds[2] << "\n";
  const Result r = run(base + "--seed 9 --resume --list " + quote(list) + " " + quote(tmp_ / "two.desc"));
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("another model"), std::string::npos) << r.err;
  EXPECT_EQ(pcl_hfl::io::readDescriptorFile(tmp_ / "two.desc").size(), 2u);  // untouched
  // The same model resumes: only the new cloud is described.
  const Result same = run(base + "--seed 1 --resume --list " + quote(list) + " " + quote(tmp_ / "two.desc"));
  EXPECT_EQ(same.status, 0) << same.err;
  EXPECT_NE(same.err.find("1 done, 2 skipped"), std::string::npos) << same.err;
}

TEST_F(PipelineTools, OutputsToADirectoryOrStdoutAndQueriesFromAList) {
  const auto clouds = writeClouds(2);
  // One input into an existing directory (it used to be refused: "give a file").
  fs::create_directories(tmp_ / "od");
  Result r = describe(quote(clouds[0]) + " " + quote(tmp_ / "od"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(tmp_ / "od/c00.desc"));
  // '-' is stdout: text by default, one line per cloud, and no file named '-'.
  r = run("cd " + quote(tmp_.path()) + " && " + kBin + "/pcl_hfl_describe -q " + model_args_ + joined(clouds) + " -");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "-"));
  std::istringstream lines(r.out);
  std::vector<std::string> rows;
  for (std::string l; std::getline(lines, l);) rows.push_back(l);
  ASSERT_EQ(rows.size(), 2u) << r.out;
  EXPECT_EQ(rows[0].rfind(clouds[0] + " ", 0), 0u) << rows[0];
  // pcl_hfl_query reads its queries from a list too.
  ASSERT_EQ(describe("--combine" + joined(clouds) + " " + quote(tmp_ / "db.desc")).status, 0);
  ASSERT_EQ(run(kBin + "/pcl_hfl_index -o " + quote(tmp_ / "db.hfli") + " " + quote(tmp_ / "db.desc")).status, 0);
  std::ofstream(tmp_ / "q.list") << tmp_ / "db.desc" << "\n";
  r = run(kBin + "/pcl_hfl_query -i " + quote(tmp_ / "db.hfli") + " -k 1 --list " + quote(tmp_ / "q.list"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3) << r.out;  // header + one row per query
}

TEST_F(PipelineTools, QueryVerifyAddsPosesAndDumpWindowsWritesPictures) {
  // Descriptor names are the cloud paths, so --verify finds the submaps by name; a cloud queried against itself
  // is verified at the identity pose. --dump-windows writes the window clouds and the picture per input.
  const auto clouds = writeClouds(3, "v", 6000);
  fs::create_directories(tmp_ / "w");
  ASSERT_EQ(describe("--combine --dump-windows " + quote(tmp_ / "w") + joined(clouds) + " " + quote(tmp_ / "db.desc")).status, 0);
  EXPECT_TRUE(fs::exists(tmp_ / "w/v01.windows.png"));
  EXPECT_TRUE(fs::exists(tmp_ / "w/v01.windows_d5.pcd"));
  ASSERT_EQ(run(kBin + "/pcl_hfl_index -o " + quote(tmp_ / "db.hfli") + " " + quote(tmp_ / "db.desc")).status, 0);
  const Result r = run(kBin + "/pcl_hfl_query -i " + quote(tmp_ / "db.hfli") + " -k 2 --verify --verify-k 3 " +
                       quote(tmp_ / "db.desc"));
  ASSERT_EQ(r.status, 0) << r.err;
  std::istringstream lines(r.out);
  std::string header, first;
  std::getline(lines, header);
  std::getline(lines, first);
  EXPECT_NE(header.find("\tverified\tfitness\trmse\ttx\tty\ttz\troll\tpitch\tyaw\trank_before"), std::string::npos);
  std::vector<std::string> f;
  std::istringstream cells(first);
  for (std::string c; std::getline(cells, c, '\t');) f.push_back(c);
  // The map has no poses: the world_T_query columns (7) are there, empty (getline drops the last empty cell).
  EXPECT_NE(header.find("\trank_before\tworld_tx\tworld_ty\tworld_tz\tworld_qx\tworld_qy\tworld_qz\tworld_qw"),
            std::string::npos);
  ASSERT_EQ(f.size(), 23u) << first;
  EXPECT_EQ(f[17], "") << first;
  EXPECT_EQ(f[0], f[2]) << "the query's own cloud comes first";
  EXPECT_EQ(f[7], "1") << first;
  EXPECT_LT(std::abs(std::stod(f[10])), 0.05) << first;  // tx
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1 + 3 * 2) << r.out;
}

TEST_F(PipelineTools, ToolsLoadOnlyTheLibrariesTheyNeed) {
  // What the dynamic loader opens (LD_DEBUG=libs): no tool but pcl_hfl_train loads LibTorch; none loads libpcl_io
  // (whose VTK libraries cost start-up time and memory) nor libpcl_filters (and the libpcl_sample_consensus behind
  // it); describing loads no BLAS (OpenBLAS's thread pool spins for its first ~0.1 s), searching does.
  auto expectLean = [](const std::string& what, const std::string& trace) {
    ASSERT_NE(trace.find("libpcl_common"), std::string::npos) << what << ": no loader trace\n" << trace.substr(0, 500);
    EXPECT_EQ(trace.find("libtorch"), std::string::npos) << what << " loads LibTorch";
    EXPECT_EQ(trace.find("libc10"), std::string::npos) << what << " loads LibTorch's c10";
    EXPECT_EQ(trace.find("libpcl_io"), std::string::npos) << what << " loads libpcl_io";
    EXPECT_EQ(trace.find("libvtk"), std::string::npos) << what << " loads VTK";
    EXPECT_EQ(trace.find("libpcl_filters"), std::string::npos) << what << " loads libpcl_filters";
    EXPECT_EQ(trace.find("libpcl_sample_consensus"), std::string::npos) << what << " loads libpcl_sample_consensus";
  };
  for (const char* tool : {"pcl_hfl_index", "pcl_hfl_query", "pcl_hfl_eval", "pcl_hfl_describe", "pcl_hfl_bench",
                           "pcl_hfl_dataset"}) {
    const Result r = run("LD_DEBUG=libs " + kBin + "/" + tool + " --help");
    ASSERT_EQ(r.status, 0) << tool << ": " << r.err;
    expectLean(std::string(tool) + " --help", r.err);
  }
  const auto clouds = writeClouds(2);
  const Result d = run("LD_DEBUG=libs " + kBin + "/pcl_hfl_describe -q " + model_args_ + " " + joined(clouds) + " " +
                       quote(tmp_.path()));
  ASSERT_EQ(d.status, 0) << d.err.substr(d.err.size() > 2000 ? d.err.size() - 2000 : 0);
  expectLean("pcl_hfl_describe", d.err);
  EXPECT_NE(d.err.find("libdnnl"), std::string::npos) << "the forward's products are oneDNN's";
  EXPECT_EQ(d.err.find("libopenblas"), std::string::npos) << "describing loads OpenBLAS";
  ASSERT_EQ(run(kBin + "/pcl_hfl_index -o " + quote(tmp_ / "lean.hfli") + " " + quote(tmp_ / "c00.desc") + " " +
                quote(tmp_ / "c01.desc")).status, 0);
  // A .pcd query: described (by pcl_hfl_describe, whose trace is in this one too), then searched.
  const Result q = run("LD_DEBUG=libs " + kBin + "/pcl_hfl_query -i " + quote(tmp_ / "lean.hfli") + " -k 1 " +
                       model_args_ + " " + quote(clouds[0]));
  ASSERT_EQ(q.status, 0) << q.err.substr(q.err.size() > 2000 ? q.err.size() - 2000 : 0);
  expectLean("pcl_hfl_query on a .pcd", q.err);
}

TEST_F(PipelineTools, DescribeRunsOnJemallocWithTheToolsOptions) {
#ifndef PCL_HFL_TOOLS_USE_JEMALLOC
  GTEST_SKIP() << "the tools were built without jemalloc (a sanitizer build)";
#endif
  const auto clouds = writeClouds(1);
  // jemalloc's statistics at exit list the options in force: stats_print from the environment, the rest from the
  // tool's malloc_conf. Under glibc's malloc nothing is printed.
  const Result r = run("MALLOC_CONF=stats_print:true " + kBin + "/pcl_hfl_describe -q " + model_args_ + " " +
                       joined(clouds) + " " + quote(tmp_ / "j.desc"));
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* option : {"opt.narenas: 1", "opt.thp: \"always\"", "opt.dirty_decay_ms: -1", "opt.oversize_threshold: 0"})
    EXPECT_NE(r.err.find(option), std::string::npos) << option << " not in jemalloc's statistics";
}

TEST_F(PipelineTools, ProgressLinesWhenStderrIsNotATerminal) {
  const auto clouds = writeClouds(4);
  fs::create_directories(tmp_ / "p");
  const Result r = run("PCL_HFL_PROGRESS_SECONDS=0.001 " + kBin + "/pcl_hfl_describe " + model_args_ + joined(clouds) +
                       " " + quote(tmp_ / "p"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("pcl_hfl_describe: progress "), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << "no terminal control characters in a log";
}

TEST_F(PipelineTools, ModelOnlyConfigWithoutDatasetIsRefusedWithTheFlagToGive) {
  // An official-style [MODEL]-only config of a generic name: no silent guess of the normalization.
  const auto clouds = writeClouds(1);
  const std::string cfg = tmp_ / "generic_cfg.txt";
  std::ofstream(cfg) << pcl_hfl_test::tinyModelConfig();
  const Result r = run(kBin + "/pcl_hfl_describe -q --random-weights --model-config " + quote(cfg) + " " +
                       quote(clouds[0]) + " " + quote(tmp_ / "x.desc"));
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("--normalize"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "x.desc"));
  EXPECT_EQ(run(kBin + "/pcl_hfl_describe -q --random-weights --no-normalize --model-config " + quote(cfg) + " " +
                quote(clouds[0]) + " " + quote(tmp_ / "x.desc")).status, 0);
}

}  // namespace
