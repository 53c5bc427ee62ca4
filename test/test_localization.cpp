// SPDX-License-Identifier: BSD-3-Clause
// Localization against a prior map: full 6-DoF poses of the map's entries (positions CSV with orientations,
// manifests, KITTI and TUM files matched to names, the .hfli round trip), the query's pose in the map frame from a
// verified match (world_T_query in TSV, JSON and TUM), and pcl_hfl_index + pcl_hfl_query on a synthetic revisit.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <pcl_hfl/datasets/map_poses.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/match_report.h>
#include <pcl_hfl/retrieval/positions.h>

#include "synthetic_world.h"
#include "test_support.h"

using pcl_hfl::retrieval::Position;
using pcl_hfl_test::TempDir;
namespace datasets = pcl_hfl::datasets;
namespace retrieval = pcl_hfl::retrieval;

namespace {

void write(const std::string& path, const std::string& text) { pcl_hfl::io::writeFileAtomically(path, text); }

Eigen::Isometry3d pose(double yaw_deg, double x, double y, double z, double roll_deg = 0.0) {
  Eigen::Isometry3d t(pcl_hfl_test::planar(yaw_deg, x, y, z));
  t.rotate(Eigen::AngleAxisd(roll_deg * pcl_hfl_test::kPi / 180, Eigen::Vector3d::UnitX()));
  return t;
}

double angleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / pcl_hfl_test::kPi;
}

pcl_hfl::io::DescriptorSet descriptors(const std::vector<std::string>& names, int dim = 8) {
  pcl_hfl::io::DescriptorSet s;
  s.descriptor_size = dim;
  s.model.preset = "test-model";
  for (std::size_t i = 0; i < names.size(); ++i) {
    s.names.push_back(names[i]);
    for (int j = 0; j < dim; ++j) s.data.push_back(j == static_cast<int>(i % dim) ? 1.0f : 0.0f);
  }
  return s;
}

std::string kittiLine(const Eigen::Isometry3d& t) {
  std::ostringstream s;
  s.precision(17);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) s << (r || c ? " " : "") << t.matrix()(r, c);
  return s.str() + "\n";
}

}  // namespace

TEST(PositionsCsv, OrientationColumnsMakeFullPoses) {
  const TempDir tmp;
  write(tmp / "p.csv",
        "name,x,y,z,qx,qy,qz,qw\n"
        "a.pcd,1,2,3,0,0,0.7071,0.7071\n"  // 90 deg about z, as text carries it (normalized on read)
        "b.pcd,4,5,6,,,,\n"                 // a position only
        "c.pcd,7,8,,,,,\n");
  const auto r = retrieval::readPositionsCsv(tmp / "p.csv");
  ASSERT_EQ(r.size(), 3u);
  ASSERT_TRUE(r[0].position.has_orientation);
  EXPECT_NEAR(r[0].position.qz * r[0].position.qz + r[0].position.qw * r[0].position.qw, 1.0, 1e-12);
  const Eigen::Isometry3d t = retrieval::toIsometry(r[0].position);
  EXPECT_LT(angleDeg(t.rotation(), pose(90, 0, 0, 0).rotation()), 1e-9);
  EXPECT_EQ(t.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(r[1].position.has_orientation);
  EXPECT_TRUE(r[1].position.has_z);
  EXPECT_FALSE(r[2].position.has_z);
  EXPECT_THROW(retrieval::toIsometry(r[1].position), pcl_hfl::InvalidInputError);

  // The writer's text reads back as the same doubles.
  write(tmp / "back.csv", retrieval::positionsCsvText(r));
  const auto back = retrieval::readPositionsCsv(tmp / "back.csv");
  ASSERT_EQ(back.size(), 3u);
  EXPECT_EQ(back[0].position.qw, r[0].position.qw);
  EXPECT_EQ(back[0].position.qz, r[0].position.qz);
  EXPECT_FALSE(back[1].position.has_orientation);

  const std::tuple<const char*, const char*, const char*> bad[] = {
      {"name,x,y,z,qx,qy,qz\na,1,2,3,0,0,0\n", "all of qx, qy, qz, qw", "bad.csv:1"},
      {"name,x,y,z,qx,qy,qz,qw\na,1,2,,0,0,0,1\n", "needs a z", "bad.csv:2"},
      {"name,x,y,z,qx,qy,qz,qw\na,1,2,3,0,0,0,0\n", "norm zero", "bad.csv:2"},
      {"name,x,y,z,qx,qy,qz,qw\na,1,2,3,0,,0,1\n", "all of qx, qy, qz, qw", "bad.csv:2"},
      {"name,x,y,z,qx,qy,qz,qw\na,1,2,3,0,0,nan,1\n", "finite", "bad.csv:2"},
  };
  for (const auto& [text, message, where] : bad) {
    write(tmp / "bad.csv", text);
    try {
      retrieval::readPositionsCsv(tmp / "bad.csv");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const pcl_hfl::FormatError& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(where), std::string::npos) << e.what();
    }
  }
}

TEST(IndexPoses, FullPosesSurviveSaveAndLoadBesidePositions) {
  const TempDir tmp;
  retrieval::DescriptorIndex index;
  index.add(descriptors({"a", "b", "c", "d"}));
  const Eigen::Isometry3d world_T_a = pose(33, 10, -4, 1.5, 7);
  index.setPosition(0, retrieval::positionFromPose(world_T_a));
  Position b;
  b.x = 1, b.y = 2;
  index.setPosition(1, b);
  index.setPosition(3, retrieval::positionFromPose(pose(-120, 0, 0, 0)));
  Position no_z = retrieval::positionFromPose(world_T_a);
  no_z.has_z = false;
  EXPECT_THROW(index.setPosition(2, no_z), pcl_hfl::InvalidInputError);
  index.save(tmp / "m.hfli");
  const auto back = retrieval::DescriptorIndex::load(tmp / "m.hfli");
  const auto a = back.getPosition(0);
  ASSERT_TRUE(a && a->has_orientation);
  EXPECT_TRUE(retrieval::toIsometry(*a).isApprox(world_T_a, 1e-12));
  ASSERT_TRUE(back.getPosition(1));
  EXPECT_FALSE(back.getPosition(1)->has_orientation);
  EXPECT_FALSE(back.getPosition(1)->has_z);
  EXPECT_FALSE(back.getPosition(2));
  EXPECT_TRUE(back.getPosition(3)->has_orientation);

  // A pose record whose quaternion is not a unit one is a corrupt file, not a rotation (the checksum is fixed up,
  // as a writer with a bug would have written it).
  std::string bytes = pcl_hfl::io::readFile(tmp / "m.hfli");
  const double qw = a->qw;
  const std::size_t at = bytes.find(std::string(reinterpret_cast<const char*>(&qw), sizeof qw));
  ASSERT_NE(at, std::string::npos);
  const double twice = 2.0 * qw;
  bytes.replace(at, sizeof twice, reinterpret_cast<const char*>(&twice), sizeof twice);
  pcl_hfl_test::fixTrailingCrc(bytes);
  write(tmp / "bad.hfli", bytes);
  try {
    retrieval::DescriptorIndex::load(tmp / "bad.hfli");
    ADD_FAILURE() << "loaded a non-unit quaternion";
  } catch (const pcl_hfl::FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad position record"), std::string::npos) << e.what();
  }
}

TEST(MapPoses, EveryFormatIsDetectedAndMatchedToTheNames) {
  const TempDir tmp;
  const std::vector<Eigen::Isometry3d> truth = {pose(0, 0, 0, 0), pose(10, 1, 0, 0.1), pose(20, 2, 0.5, 0.2, 3)};
  std::string kitti, tum;
  char line[256];
  for (std::size_t i = 0; i < truth.size(); ++i) {
    kitti += kittiLine(truth[i]);
    const Eigen::Quaterniond q(truth[i].rotation());
    std::snprintf(line, sizeof line, "%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", 1597042001.25 + i,
                  truth[i].translation().x(), truth[i].translation().y(), truth[i].translation().z(), q.x(), q.y(),
                  q.z(), q.w());
    tum += line;
  }
  write(tmp / "poses.txt", kitti);
  write(tmp / "traj.tum", "# time tx ty tz qx qy qz qw\n" + tum);
  write(tmp / "p.csv", "name,x,y\nrun/000001.pcd,1,2\n");
  write(tmp / "m.csv", "file,x,y,z,qx,qy,qz,qw\nscans/000002.pcd,5,6,7,0,0,0,1\n");
  EXPECT_EQ(datasets::detectPoseFileFormat(tmp / "poses.txt"), datasets::PoseFileFormat::kKitti);
  EXPECT_EQ(datasets::detectPoseFileFormat(tmp / "traj.tum"), datasets::PoseFileFormat::kTum);
  EXPECT_EQ(datasets::detectPoseFileFormat(tmp / "p.csv"), datasets::PoseFileFormat::kPositions);
  EXPECT_EQ(datasets::detectPoseFileFormat(tmp / "m.csv"), datasets::PoseFileFormat::kManifest);
  write(tmp / "commas.csv", ",\n");  // found by fuzz_pose_files: no field at all
  EXPECT_EQ(datasets::detectPoseFileFormat(tmp / "commas.csv"), datasets::PoseFileFormat::kPositions);
  write(tmp / "odd.txt", "1 2 3\n");
  EXPECT_THROW(datasets::detectPoseFileFormat(tmp / "odd.txt"), pcl_hfl::FormatError);

  EXPECT_EQ(datasets::nameStem("run/scans/000012.pcd"), "000012");
  EXPECT_EQ(datasets::nameStem("1597042001.250000.pcd"), "1597042001.250000");
  EXPECT_EQ(datasets::nameStem("1597042001.250000"), "1597042001.250000");
  EXPECT_EQ(datasets::frameNumberOf("run/scans/000012.pcd"), std::optional<std::size_t>(12));
  EXPECT_FALSE(datasets::frameNumberOf("12.abc.pcd"));  // stem "12.abc": not a frame number
  EXPECT_FALSE(datasets::frameNumberOf("1597042001.25.pcd"));
  EXPECT_FALSE(datasets::frameNumberOf("1234567890123.pcd"));  // more digits than any frame count
  EXPECT_EQ(datasets::timeOf("1597042001.250000.pcd"), std::optional<double>(1597042001.25));
  EXPECT_FALSE(datasets::timeOf("scan_7.pcd"));
  EXPECT_FALSE(datasets::timeOf("inf.pcd"));

  // Times of names: the stem itself, or line i of a times file for frame i.
  EXPECT_EQ(datasets::timesOfNames({"a/12.5.pcd", "b/3.pcd"}, ""), (std::vector<double>{12.5, 3.0}));
  write(tmp / "times.txt", "100.5\n101.5\n102.5\n");
  EXPECT_EQ(datasets::timesOfNames({"s/000002.pcd", "s/000000.pcd"}, tmp / "times.txt"),
            (std::vector<double>{102.5, 100.5}));
  EXPECT_THROW(datasets::timesOfNames({"s/000003.pcd"}, tmp / "times.txt"), pcl_hfl::InvalidInputError);
  EXPECT_THROW(datasets::timesOfNames({"s/first.pcd"}, ""), pcl_hfl::InvalidInputError);
  EXPECT_THROW(datasets::timesOfNames({"s/000000.pcd"}, tmp / "missing.txt"), pcl_hfl::IOError);

  // KITTI: line i belongs to the name whose stem is i; names of no line are left alone.
  const auto k = datasets::readMapPoses(tmp / "poses.txt", datasets::PoseFileFormat::kKitti,
                                        {"scans/000002.pcd", "scans/000000.pcd", "scans/000007.pcd", "other.pcd"});
  ASSERT_EQ(k.size(), 2u);
  EXPECT_EQ(k[0].name, "scans/000002.pcd");
  EXPECT_TRUE(retrieval::toIsometry(k[0].position).isApprox(truth[2], 1e-9));
  EXPECT_EQ(k[1].name, "scans/000000.pcd");
  // Two runs' scans of one number: one trajectory cannot give both.
  EXPECT_THROW(datasets::readMapPoses(tmp / "poses.txt", datasets::PoseFileFormat::kKitti,
                                      {"run1/000001.pcd", "run2/000001.pcd"}),
               pcl_hfl::InvalidInputError);
  EXPECT_THROW(datasets::readMapPoses(tmp / "poses.txt", datasets::PoseFileFormat::kKitti, {"a.pcd"}),
               pcl_hfl::InvalidInputError);

  // TUM: by the time in the name, to 1 ms.
  const auto t = datasets::readMapPoses(tmp / "traj.tum", datasets::PoseFileFormat::kTum,
                                        {"Clouds/1597042002.2504.pcd", "Clouds/1597042009.25.pcd"});
  ASSERT_EQ(t.size(), 1u);
  EXPECT_TRUE(retrieval::toIsometry(t[0].position).isApprox(truth[1], 1e-6));

  // Manifest: by the file the name points to, relative to the manifest's folder.
  const auto m = datasets::readMapPoses(tmp / "m.csv", datasets::PoseFileFormat::kManifest,
                                        {tmp / "scans/000002.pcd", tmp / "scans/000001.pcd"});
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].name, tmp / "scans/000002.pcd");
  EXPECT_TRUE(m[0].position.has_orientation);
  EXPECT_EQ(m[0].position.z, 7.0);

  write(tmp / "bad.tum", "1 0 0 0 0 0 0 2\n");
  EXPECT_THROW(datasets::readTumPoses(tmp / "bad.tum"), pcl_hfl::FormatError);
  write(tmp / "bad.tum", "1 0 0 0 0 0 0 1 9\n");
  EXPECT_THROW(datasets::readTumPoses(tmp / "bad.tum"), pcl_hfl::FormatError);
}

TEST(Localization, AVerifiedMatchPutsTheQueryInTheMapFrame) {
  retrieval::DescriptorIndex index;
  index.add(descriptors({"map/000000.pcd", "map/000001.pcd", "map/000002.pcd"}));
  const Eigen::Isometry3d world_T_1 = pose(75, 100, 50, 2, 4);
  index.setPosition(1, retrieval::positionFromPose(world_T_1));
  Position only_xy;
  only_xy.x = 3, only_xy.y = 4;
  index.setPosition(2, only_xy);
  const Eigen::Isometry3d match_T_query = pose(12, 1.5, -0.5, 0.1);

  retrieval::QueryResult r;
  r.query = "q/000007.pcd";
  r.matches = {{2, 0.1f}, {1, 0.2f}, {0, 0.3f}};  // verified first: 2 (no pose) and 1; 0 not verified
  r.checks.resize(3);
  r.checks[0].verified = r.checks[1].verified = true;
  r.checks[1].candidate_T_query = match_T_query.matrix();
  EXPECT_FALSE(retrieval::worldTQuery(index, r.matches[0], r.checks[0]));  // a position is not a pose
  EXPECT_FALSE(retrieval::worldTQuery(index, r.matches[2], r.checks[2]));  // not verified
  const auto l = retrieval::localize(index, r);
  ASSERT_TRUE(l);
  EXPECT_EQ(l->rank, 1u);
  const Eigen::Isometry3d want = world_T_1 * match_T_query;
  EXPECT_TRUE(l->world_T_query.isApprox(want, 1e-12));

  std::ostringstream tsv, json, tum;
  retrieval::writeMatchesTsv(tsv, index, {r});
  std::istringstream rows(tsv.str());
  std::string header, row1, row2;
  std::getline(rows, header), std::getline(rows, row1), std::getline(rows, row2);
  EXPECT_NE(header.find("\tworld_tx\tworld_ty\tworld_tz\tworld_qx\tworld_qy\tworld_qz\tworld_qw"), std::string::npos);
  auto fields = [](const std::string& s) {
    std::vector<std::string> f;
    std::istringstream in(s);
    for (std::string x; std::getline(in, x, '\t');) f.push_back(x);
    if (!s.empty() && s.back() == '\t') f.push_back("");
    return f;
  };
  const auto h = fields(header), f1 = fields(row1), f2 = fields(row2);
  ASSERT_EQ(f1.size(), h.size()) << row1;
  ASSERT_EQ(f2.size(), h.size()) << row2;
  EXPECT_EQ(f1[h.size() - 1], "");  // rank 1: no pose, no world pose
  EXPECT_NEAR(std::stod(f2[h.size() - 7]), want.translation().x(), 1e-9);
  EXPECT_NEAR(std::stod(f2[h.size() - 5]), want.translation().z(), 1e-9);

  retrieval::writeMatchesJson(json, index, {r});
  const auto j = nlohmann::json::parse(json.str());
  EXPECT_FALSE(j[0]["matches"][0]["verification"].contains("world_T_query"));
  const auto w = j[0]["matches"][1]["verification"]["world_T_query"].get<std::vector<double>>();
  ASSERT_EQ(w.size(), 16u);
  EXPECT_NEAR(w[3], want.translation().x(), 1e-9);
  EXPECT_EQ(j[0]["matches"][1]["position"]["q"].size(), 4u);

  retrieval::QueryResult unverified = r;
  for (auto& c : unverified.checks) c.verified = false;
  EXPECT_EQ(retrieval::writeLocalizationTum(tum, index, {r, unverified}, {42.5, 43.0}), 1u);
  std::istringstream tl(tum.str());
  double v[8];
  for (double& x : v) tl >> x;
  EXPECT_EQ(v[0], 42.5);
  EXPECT_NEAR(v[1], want.translation().x(), 1e-12);
  const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
  EXPECT_LT(angleDeg(q.toRotationMatrix(), want.rotation()), 1e-9);
  EXPECT_THROW(retrieval::writeLocalizationTum(tum, index, {r}, {}), pcl_hfl::InvalidInputError);
}

// The tools end to end: a map drive around a block written as a sequence (KITTI poses), indexed with its poses;
// the revisit, 0.7 m to the side and turned 8 degrees, queried with --verify: its TUM trajectory is the true one.
TEST(LocalizationTool, QueryPrintsTheMapFramePosesOfARevisit) {
  const std::string bin = std::string(PCL_HFL_BINARY_DIR);
  if (!pcl_hfl_test::pathExists(bin + "/pcl_hfl_query") || !pcl_hfl_test::pathExists(bin + "/pcl_hfl_describe"))
    GTEST_SKIP() << "the tools are not built";
  constexpr unsigned kWorld = 11;
  const TempDir tmp;
  std::vector<Eigen::Isometry3d> map_poses;
  datasets::SequenceWriter map(tmp / "map", datasets::SequenceLayout::kSequence);
  for (int k = 0; k < 20; ++k) {  // around a 30 m square every 6 m, then on along the first side
    const int side = (k / 5) % 4, step = k % 5;
    const double s = -15.0 + 6.0 * step;
    const double x[4] = {s, 15.0, -s, -15.0}, y[4] = {-15.0, s, 15.0, -s};
    map_poses.emplace_back(pcl_hfl_test::planar(90.0 * side, x[side], y[side]));
    map.add(pcl_hfl_test::scan(kWorld, map_poses.back().matrix(), 100 + k), map_poses.back(), 2.0 * k);
  }
  map.finish();
  std::vector<Eigen::Isometry3d> truth;
  datasets::SequenceWriter queries(tmp / "q", datasets::SequenceLayout::kSequence);
  for (int k = 0; k < 4; ++k) {
    truth.push_back(map_poses[k] * Eigen::Isometry3d(pcl_hfl_test::planar(8.0, 0.0, 0.7)));
    queries.add(pcl_hfl_test::scan(kWorld, truth.back().matrix(), 500 + k), truth.back(), 1000.0 + k);
  }
  queries.finish();

  int rc = -1;
  std::string out = pcl_hfl_test::runCommand("cd '" + tmp.path() + "' && '" + bin +
                                                 "/pcl_hfl_describe' -q --combine map/scans/*.pcd map.desc 2>&1 && '" +
                                                 bin + "/pcl_hfl_index' -o map.hfli --positions map/poses.txt map.desc 2>&1",
                                             &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("(kitti): 20 of 20 poses matched"), std::string::npos) << out;
  out = pcl_hfl_test::runCommand("cd '" + tmp.path() + "' && PCL_HFL_PROGRESS_SECONDS=0.000001 '" + bin +
                                     "/pcl_hfl_query' -i map.hfli -k 1 --verify-k 20 --verify --format tum "
                                     "--query-times q/times.txt -o q.tum q/scans/*.pcd 2>&1",
                                 &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("4 localized in the map frame"), std::string::npos) << out;
  EXPECT_NE(out.find("pcl_hfl_query: progress 3/4"), std::string::npos) << out;  // plain lines off a terminal
  const auto got = datasets::readTumPoses(tmp / "q.tum");
  ASSERT_EQ(got.size(), truth.size());
  for (std::size_t i = 0; i < truth.size(); ++i) {
    EXPECT_EQ(got[i].time, 1000.0 + static_cast<double>(i));
    EXPECT_LT((got[i].pose.translation() - truth[i].translation()).norm(), 0.2) << i;
    EXPECT_LT(angleDeg(got[i].pose.rotation(), truth[i].rotation()), 1.0) << i;
  }

  // -q: the same trajectory, nothing on stderr (no progress, no summary).
  out = pcl_hfl_test::runCommand("cd '" + tmp.path() + "' && '" + bin +
                                     "/pcl_hfl_query' -q -i map.hfli -k 1 --verify-k 20 --verify --format tum "
                                     "--query-times q/times.txt -o q2.tum q/scans/*.pcd 2>&1",
                                 &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(out, "");
  EXPECT_EQ(pcl_hfl::io::readFile(tmp / "q2.tum"), pcl_hfl::io::readFile(tmp / "q.tum"));

  // Usage errors: TUM without verification, times without TUM; input errors: a query without a time.
  for (const std::string& bad : {std::string(" --format tum q/scans/000000.pcd"),
                                 std::string(" --query-times q/times.txt q/scans/000000.pcd")}) {
    out = pcl_hfl_test::runCommand("cd '" + tmp.path() + "' && '" + bin + "/pcl_hfl_query' -i map.hfli" + bad +
                                       " 2>&1",
                                   &rc);
    EXPECT_EQ(rc, 2) << out;
  }
  out = pcl_hfl_test::runCommand("cd '" + tmp.path() + "' && cp q/scans/000000.pcd q/first.pcd && '" + bin +
                                     "/pcl_hfl_query' -i map.hfli --verify --format tum q/first.pcd 2>&1",
                                 &rc);
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("stands for no time"), std::string::npos) << out;
}
