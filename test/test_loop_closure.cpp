// SPDX-License-Identifier: BSD-3-Clause
// LoopClosureDetector on a synthetic drive around a block that comes back to its start: the revisits close with
// the true relative pose, nothing closes within the travel gap, time alone works without poses; the closure files
// (TSV, g2o, picture) read back; bad keyframes are refused.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/verification/loop_closure_detector.h>
#include <pcl_hfl/verification/loop_closure_files.h>

#include "png_probe.h"
#include "synthetic_world.h"
#include "test_support.h"

using pcl_hfl::LoopClosureDetector;
using pcl_hfl_test::TempDir;

namespace {

constexpr unsigned kWorld = 11;

struct Drive {
  std::vector<Eigen::Isometry3d> poses;
  std::vector<pcl_hfl::PointMatrix> scans;
  std::vector<std::vector<float>> descriptors;
  std::size_t first_revisit = 0;
};

/** A place descriptor that only knows where it was taken (smooth in position, blind to heading): retrieval that is
 *  right about places, so the test is about what the detector does with it. */
std::vector<float> placeDescriptor(const Eigen::Vector3d& p) {
  std::vector<float> d;
  double norm = 0.0;
  for (int i = 0; i < 16; ++i)
    for (int j = 0; j < 16; ++j) {
      const double dx = p.x() - (-40.0 + 80.0 * i / 15.0), dy = p.y() - (-40.0 + 80.0 * j / 15.0);
      d.push_back(static_cast<float>(std::exp(-(dx * dx + dy * dy) / (2.0 * 8.0 * 8.0))));
      norm += double(d.back()) * d.back();
    }
  for (float& v : d) v = static_cast<float>(v / std::sqrt(norm));
  return d;
}

/** Around a 30 m square every 3 m (40 keyframes), then the first 5 places again 0.7 m to the side, turned 8°. */
const Drive& drive() {
  static const Drive d = [] {
    Drive out;
    std::vector<Eigen::Matrix4d> path;
    for (int k = 0; k < 40; ++k) {
      const int side = k / 10, step = k % 10;
      const double s = -15.0 + 3.0 * step;
      const double x[4] = {s, 15.0, -s, -15.0}, y[4] = {-15.0, s, 15.0, -s};
      path.push_back(pcl_hfl_test::planar(90.0 * side, x[side], y[side]));
    }
    out.first_revisit = path.size();
    for (int k = 0; k < 5; ++k) path.push_back(path[k] * pcl_hfl_test::planar(8.0, 0.0, 0.7));
    for (std::size_t k = 0; k < path.size(); ++k) {
      out.poses.emplace_back(path[k]);
      out.scans.push_back(pcl_hfl_test::scan(kWorld, path[k], 100 + static_cast<unsigned>(k)));
      out.descriptors.push_back(placeDescriptor(out.poses.back().translation()));
    }
    return out;
  }();
  return d;
}

LoopClosureDetector run(const LoopClosureDetector::Options& o, bool with_poses) {
  const Drive& d = drive();
  LoopClosureDetector detector(256, o);
  for (std::size_t k = 0; k < d.poses.size(); ++k) {
    LoopClosureDetector::Keyframe kf;
    if (with_poses) kf.pose = d.poses[k];
    kf.time = 2.0 * static_cast<double>(k);
    detector.add(d.descriptors[k], d.scans[k], kf);
  }
  return detector;
}

}  // namespace

TEST(LoopClosureDetector, RevisitsCloseWithTheTruePoseAndNothingCloseInTravel) {
  const Drive& d = drive();
  const LoopClosureDetector detector = run({}, true);
  std::vector<bool> closed(d.poses.size(), false);
  for (const pcl_hfl::LoopClosure& c : detector.getClosures()) {
    SCOPED_TRACE(std::to_string(c.query) + " -> " + std::to_string(c.match));
    EXPECT_GE(detector.getTravel(c.query) - detector.getTravel(c.match), 30.0);
    const auto [dt, dr] = pcl_hfl::poseError(d.poses[c.match].inverse() * d.poses[c.query],
                                             Eigen::Isometry3d(c.verification.candidate_T_query));
    EXPECT_LT(dt, 0.2);
    EXPECT_LT(dr, 1.0);
    EXPECT_TRUE(c.verification.verified);
    closed[c.query] = true;
  }
  for (std::size_t k = d.first_revisit; k < d.poses.size(); ++k) EXPECT_TRUE(closed[k]) << "revisit " << k;
  const pcl_hfl::LoopClosureScore s = pcl_hfl::scoreLoopClosures(detector, d.poses);
  EXPECT_EQ(s.correct, s.closures);
  EXPECT_GE(s.revisits, 5u);
  EXPECT_GE(s.recall(), 0.8);
  ASSERT_EQ(s.correct_closures.size(), s.closures);

  // A far larger gap than the drive: nothing may close.
  LoopClosureDetector::Options far;
  far.min_travel = 1000.0;
  EXPECT_TRUE(run(far, true).getClosures().empty());
}

TEST(LoopClosureDetector, WithoutPosesTheTimeGapDecides) {
  const Drive& d = drive();
  LoopClosureDetector::Options o;
  o.min_time_gap = 40.0;  // 20 keyframes: half the block
  const LoopClosureDetector detector = run(o, false);
  std::vector<bool> closed(d.poses.size(), false);
  for (const pcl_hfl::LoopClosure& c : detector.getClosures()) {
    EXPECT_GE(c.query - c.match, 20u);
    closed[c.query] = true;
  }
  for (std::size_t k = d.first_revisit; k < d.poses.size(); ++k) EXPECT_TRUE(closed[k]) << "revisit " << k;
}

TEST(LoopClosureDetector, ClosureFilesReadBack) {
  const Drive& d = drive();
  const LoopClosureDetector detector = run({}, true);
  const auto& closures = detector.getClosures();
  ASSERT_FALSE(closures.empty());
  const TempDir tmp;
  std::vector<std::string> names;
  for (std::size_t k = 0; k < d.poses.size(); ++k) names.push_back("kf" + std::to_string(k));

  pcl_hfl::io::writeLoopClosuresTsv(tmp / "c.tsv", closures, names);
  std::istringstream tsv(pcl_hfl::io::readFile(tmp / "c.tsv"));
  std::string line;
  std::getline(tsv, line);
  EXPECT_EQ(line.rfind("query\tmatch\t", 0), 0u);
  for (const pcl_hfl::LoopClosure& c : closures) {
    ASSERT_TRUE(std::getline(tsv, line));
    std::istringstream f(line);
    std::string q, m;
    std::size_t qi, mi;
    double distance, fitness, rmse, x, y, z, qx, qy, qz, qw;
    f >> q >> m >> qi >> mi >> distance >> fitness >> rmse >> x >> y >> z >> qx >> qy >> qz >> qw;
    ASSERT_TRUE(f) << line;
    EXPECT_EQ(q, names[c.query]);
    EXPECT_EQ(m, names[c.match]);
    EXPECT_EQ(qi, c.query);
    EXPECT_NEAR(distance, c.distance, 1e-6);
    const Eigen::Matrix4d& t = c.verification.candidate_T_query;
    EXPECT_EQ(x, t(0, 3));  // 17 digits: the same doubles
    EXPECT_EQ(z, t(2, 3));
    const Eigen::Quaterniond back(qw, qx, qy, qz);
    // The registration's rotation is orthonormal to float precision; the quaternion is its nearest rotation.
    EXPECT_LT((back.toRotationMatrix() - t.topLeftCorner<3, 3>()).norm(), 1e-6);
  }
  EXPECT_FALSE(std::getline(tsv, line)) << "extra line: " << line;

  pcl_hfl::io::writeLoopClosuresG2o(tmp / "c.g2o", closures, d.poses);
  std::istringstream g2o(pcl_hfl::io::readFile(tmp / "c.g2o"));
  std::size_t vertices = 0, edges = 0;
  while (std::getline(g2o, line)) {
    std::istringstream f(line);
    std::string tag;
    f >> tag;
    if (tag == "VERTEX_SE3:QUAT") {
      std::size_t id;
      double x, y, z;
      f >> id >> x >> y >> z;
      EXPECT_EQ(id, vertices);
      EXPECT_EQ(x, d.poses[id].translation().x());
      ++vertices;
      continue;
    }
    ASSERT_EQ(tag, "EDGE_SE3:QUAT") << line;
    const pcl_hfl::LoopClosure& c = closures[edges++];
    std::size_t from, to;
    double pose[7];
    f >> from >> to;
    for (double& v : pose) f >> v;
    EXPECT_EQ(from, c.match);
    EXPECT_EQ(to, c.query);
    Eigen::Matrix<double, 6, 6> info;
    for (int r = 0; r < 6; ++r)
      for (int k = r; k < 6; ++k) {
        f >> info(r, k);
        info(k, r) = info(r, k);
      }
    ASSERT_TRUE(f) << line;
    double rest;
    EXPECT_FALSE(f >> rest) << "more than 21 information entries";
    // g2o's rotation error is half the rotation vector: those rows and columns carry twice the weight each.
    const Eigen::Matrix<double, 6, 6>& ours = c.verification.information;
    EXPECT_NEAR(info(0, 0), ours(0, 0), 1e-6 * ours(0, 0));
    EXPECT_NEAR(info(5, 5), 4.0 * ours(5, 5), 1e-6 * ours(5, 5));
    EXPECT_NEAR(info(0, 4), 2.0 * ours(0, 4), 1e-6 * std::abs(ours(0, 4)) + 1e-9);
    // Walls and ground pin every direction: the information is positive definite.
    using Info = Eigen::Matrix<double, 6, 6>;
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Info>(info).eigenvalues()(0), 0.0);
  }
  EXPECT_EQ(vertices, d.poses.size());
  EXPECT_EQ(edges, closures.size());

  const pcl_hfl::LoopClosureScore s = pcl_hfl::scoreLoopClosures(detector, d.poses);
  pcl_hfl::io::writeLoopClosureMap(tmp / "c.png", closures, d.poses, s.correct_closures, "TEST");
  const pcl_hfl_test::PngPixels png = pcl_hfl_test::decodePng(pcl_hfl::io::readFile(tmp / "c.png"));
  EXPECT_EQ(png.width, 900);
  EXPECT_GT(pcl_hfl_test::countColour(png, 44, 160, 44), 50u);  // right closures drawn green
  EXPECT_EQ(pcl_hfl_test::countColour(png, 214, 39, 40), 0u);   // and none red

  EXPECT_THROW(pcl_hfl::io::writeLoopClosuresTsv(tmp / "x.tsv", closures, {"only"}), pcl_hfl::InvalidInputError);
  EXPECT_THROW(pcl_hfl::io::writeLoopClosureMap(tmp / "x.png", closures, {}, {}, ""), pcl_hfl::InvalidInputError);
}

TEST(LoopClosureDetector, BadKeyframesAreRefused) {
  const Drive& d = drive();
  EXPECT_THROW(LoopClosureDetector(0), pcl_hfl::InvalidInputError);
  LoopClosureDetector::Options bad;
  bad.candidates = 0;
  EXPECT_THROW(LoopClosureDetector(256, bad), pcl_hfl::InvalidInputError);

  LoopClosureDetector detector(256);
  LoopClosureDetector::Keyframe posed;
  posed.pose = d.poses[0];
  posed.time = 5.0;
  const auto refused = [&](const std::vector<float>& desc, const pcl_hfl::PointMatrix& pts,
                           const LoopClosureDetector::Keyframe& k, const std::string& why) {
    try {
      detector.add(desc, pts, k);
      ADD_FAILURE() << "accepted: " << why;
    } catch (const pcl_hfl::InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  };
  refused(std::vector<float>(255, 0.1f), d.scans[0], posed, "expected 256");
  std::vector<float> nan = d.descriptors[0];
  nan[3] = std::nanf("");
  refused(nan, d.scans[0], posed, "not finite");
  refused(d.descriptors[0], pcl_hfl::PointMatrix(0, 3), posed, "keyframe 0");
  LoopClosureDetector::Keyframe unposed;
  refused(d.descriptors[0], d.scans[0], unposed, "minimum time gap");
  EXPECT_EQ(detector.size(), 0u);  // nothing refused was kept

  detector.add(d.descriptors[0], d.scans[0], posed);
  unposed.time = 6.0;
  refused(d.descriptors[1], d.scans[1], unposed, "every keyframe or for none");
  LoopClosureDetector::Options timed;
  timed.min_time_gap = 10.0;
  LoopClosureDetector by_time(256, timed);
  LoopClosureDetector::Keyframe t;
  t.time = 5.0;
  by_time.add(d.descriptors[0], d.scans[0], t);
  t.time = 4.0;
  EXPECT_THROW(by_time.add(d.descriptors[1], d.scans[1], t), pcl_hfl::InvalidInputError);
  EXPECT_EQ(detector.size(), 1u);
}

// Poses that disagree with the registration by far more than odometry drifts (here: the revisits' poses moved
// 20 m away) refuse the closure; without the check it is taken.
TEST(LoopClosureDetector, ClosuresFarFromThePosesAreRefused) {
  const Drive& d = drive();
  const auto closuresOf = [&](const LoopClosureDetector::Options& o) {
    LoopClosureDetector detector(256, o);
    for (std::size_t k = 0; k < d.poses.size(); ++k) {
      LoopClosureDetector::Keyframe kf;
      kf.pose = d.poses[k];
      if (k >= d.first_revisit) kf.pose->translation().x() += 20.0;
      kf.time = 2.0 * static_cast<double>(k);
      detector.add(d.descriptors[k], d.scans[k], kf);
    }
    std::size_t revisits = 0;
    for (const pcl_hfl::LoopClosure& c : detector.getClosures()) revisits += c.query >= d.first_revisit;
    return revisits;
  };
  LoopClosureDetector::Options strict;
  strict.max_drift = 0.05;  // 6 m + 3 m over the block's 120 m
  EXPECT_EQ(closuresOf(strict), 0u);
  LoopClosureDetector::Options off;
  off.max_drift = std::numeric_limits<double>::infinity();
  EXPECT_EQ(closuresOf(off), 5u);
}

// pcl_hfl_loops over the drive written as a sequence (default model): the three files, one row per closure it
// reports, every closure right by pose; bad usage exits 2, a missing sequence 1, each with one line.
TEST(LoopsTool, WritesTheClosureFilesOfASequence) {
  const std::string bin = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_loops";
  if (!pcl_hfl_test::pathExists(bin)) GTEST_SKIP() << bin << " is not built";
  const Drive& d = drive();
  const TempDir tmp;
  pcl_hfl::datasets::SequenceWriter writer(tmp / "seq", pcl_hfl::datasets::SequenceLayout::kSequence);
  for (std::size_t k = 0; k < d.poses.size(); ++k) writer.add(d.scans[k], d.poses[k], 2.0 * static_cast<double>(k));
  writer.finish();
  int rc = -1;
  const std::string out =
      pcl_hfl_test::runCommand(bin + " -q --evaluate --threads 2 '" + (tmp / "seq") + "' '" + (tmp / "out") + "' 2>&1", &rc);
  ASSERT_EQ(rc, 0) << out;
  const std::size_t at = out.find(" closures over 45 keyframes");
  ASSERT_NE(at, std::string::npos) << out;
  const std::size_t reported = std::stoul(out.substr(out.rfind(' ', at - 1) + 1));
  std::istringstream tsv(pcl_hfl::io::readFile(tmp / "out/closures.tsv"));
  std::size_t rows = 0;
  for (std::string line; std::getline(tsv, line);) rows += line.rfind("query\t", 0) != 0;
  EXPECT_GE(reported, 1u) << out;  // the revisits of the block, at least
  EXPECT_EQ(rows, reported);
  EXPECT_NE(out.find("right " + std::to_string(reported) + " of " + std::to_string(reported)), std::string::npos) << out;
  std::istringstream g2o(pcl_hfl::io::readFile(tmp / "out/closures.g2o"));
  std::size_t vertices = 0, edges = 0;
  for (std::string line; std::getline(g2o, line);) {
    vertices += line.rfind("VERTEX_SE3:QUAT ", 0) == 0;
    edges += line.rfind("EDGE_SE3:QUAT ", 0) == 0;
  }
  EXPECT_EQ(vertices, 45u);
  EXPECT_EQ(edges, reported);
  EXPECT_EQ(pcl_hfl_test::decodePng(pcl_hfl::io::readFile(tmp / "out/closures.png")).width, 900);

  std::string err = pcl_hfl_test::runCommand(bin + " '" + (tmp / "seq") + "' 2>&1", &rc);
  EXPECT_EQ(rc, 2) << err;
  err = pcl_hfl_test::runCommand(bin + " --candidates 0 '" + (tmp / "seq") + "' '" + (tmp / "o2") + "' 2>&1", &rc);
  EXPECT_EQ(rc, 2) << err;
  err = pcl_hfl_test::runCommand(bin + " '" + (tmp / "missing") + "' '" + (tmp / "o3") + "' 2>&1", &rc);
  EXPECT_EQ(rc, 1) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
}
