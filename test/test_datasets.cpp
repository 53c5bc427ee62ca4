// SPDX-License-Identifier: BSD-3-Clause
// Datasets: the public layouts (written in each layout, read back), region splits, map tiling, and submap generation
// on synthetic worlds and on the real MulRan sequence in ../shared/data (skipped without it).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/regions.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/datasets/submap_generator.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/digest.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>

#include "test_support.h"

using namespace pcl_hfl;
using namespace pcl_hfl::datasets;
using pcl_hfl_test::TempDir;
namespace fs = std::filesystem;

namespace {

// ---- a synthetic forest: a gently sloping ground (1 m grid) and trees (vertical poles) on a jittered 6 m grid ----

struct World {
  std::vector<Eigen::Vector3d> points;
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud{new pcl::PointCloud<pcl::PointXYZ>};

  World(double w, double h, double offset_x = 0.0, double offset_y = 0.0) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (double x = 0; x < w; x += 1.0)
      for (double y = 0; y < h; y += 1.0) points.emplace_back(x, y, ground(x, y));
    for (double x = 3; x < w; x += 6.0)
      for (double y = 3; y < h; y += 6.0) {
        const double tx = x + 2 * (u(rng) - 0.5), ty = y + 2 * (u(rng) - 0.5), height = 4 + 6 * u(rng);
        for (int k = 0; k < 60; ++k) {
          const double a = 2 * M_PI * u(rng), z = ground(tx, ty) + 0.6 + (height - 0.6) * u(rng);
          points.emplace_back(tx + 0.3 * std::cos(a), ty + 0.3 * std::sin(a), z);
        }
      }
    for (auto& p : points) p += Eigen::Vector3d(offset_x, offset_y, 0.0);
    for (const auto& p : points) cloud->push_back(pcl::PointXYZ(float(p.x() - offset_x), float(p.y() - offset_y), float(p.z())));
    tree.setInputCloud(cloud);
    offset = Eigen::Vector3d(offset_x, offset_y, 0.0);
  }
  static double ground(double x, double y) { return 0.03 * x + 0.5 * std::sin(y / 15.0); }
  /** Distance from a map point to the nearest world point. */
  double nearest(const Eigen::Vector3d& p) const {
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    const Eigen::Vector3d q = p - offset;
    tree.nearestKSearch(pcl::PointXYZ(float(q.x()), float(q.y()), float(q.z())), 1, idx, d2);
    return std::sqrt(d2[0]);
  }
  Eigen::Vector3d offset;
};

PointMatrix toMatrix(const std::vector<Eigen::Vector3d>& pts) {
  PointMatrix m(static_cast<Eigen::Index>(pts.size()), 3);
  for (std::size_t i = 0; i < pts.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = pts[i].cast<float>().transpose();
  return m;
}

Eigen::Isometry3d poseAt(double x, double y, double yaw, double roll = 0.0) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX())).toRotationMatrix();
  t.translation() = Eigen::Vector3d(x, y, World::ground(x, y) + 1.8);
  return t;
}

/** A scan: the world points within `range` of the sensor, in the sensor frame. */
PointMatrix scanAt(const World& w, const Eigen::Isometry3d& pose, double range) {
  std::vector<Eigen::Vector3d> local;
  const Eigen::Isometry3d inv = pose.inverse();
  for (const auto& p : w.points)
    if ((p - pose.translation()).head<2>().norm() <= range) local.push_back(inv * p);
  return toMatrix(local);
}

/** Writes a drive along y = 100 at 2 m/s, scans at 2 Hz, in the given layout; returns the sequence's folder. */
std::string writeDrive(const World& w, const std::string& dir, SequenceLayout layout, int frames) {
  SequenceWriter writer(dir, layout);
  for (int i = 0; i < frames; ++i) {
    const double t = 1.6e9 + 0.5 * i;
    const Eigen::Isometry3d pose = poseAt(20.0 + 1.0 * i, 100.0 + 0.2 * i, 0.3 + 0.01 * i, 0.02);
    writer.add(scanAt(w, pose, 35.0), pose, t);
  }
  writer.finish();
  return dir;
}

/** The world's points as one float64 binary PCD: a map to retile. */
void writeWorldPcd(const World& w, const std::string& path) {
  std::ofstream out(path);
  out << "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << w.points.size()
      << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << w.points.size() << "\nDATA binary\n";
  for (const auto& p : w.points) out.write(reinterpret_cast<const char*>(p.data()), 24);
}

// ---- layouts ----------------------------------------------------------------------------------------------------

TEST(Layouts, EveryLayoutRoundTripsCloudsPosesAndTimes) {
  TempDir tmp;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-20.0f, 20.0f);
  std::vector<PointMatrix> clouds;
  std::vector<Eigen::Isometry3d> poses;
  std::vector<double> times;
  for (int i = 0; i < 4; ++i) {
    PointMatrix m(50 + i, 3);
    for (Eigen::Index r = 0; r < m.rows(); ++r) m.row(r) << u(rng), u(rng), u(rng);
    clouds.push_back(m);
    poses.push_back(poseAt(10.0 * i, -3.0 * i, 0.4 * i, 0.05));
    times.push_back(1620000000.25 + 0.1 * i);
  }
  for (SequenceLayout layout : {SequenceLayout::kSequence, SequenceLayout::kKitti, SequenceLayout::kWildPlaces,
                                SequenceLayout::kPointNetVlad}) {
    const std::string dir = tmp / toString(layout);
    SequenceWriter writer(dir, layout);
    for (int i = 0; i < 4; ++i) writer.add(clouds[i], poses[i], times[i]);
    writer.finish();
    const Sequence s = readSequence(dir, layout);
    SCOPED_TRACE(toString(layout));
    EXPECT_EQ(s.name, toString(layout));
    ASSERT_EQ(s.size(), 4u);
    const bool positions_only = layout == SequenceLayout::kPointNetVlad;
    EXPECT_EQ(s.has_orientation, !positions_only);
    for (int i = 0; i < 4; ++i) {
      const io::LoadedCloud c = s.loadFrame(i);
      EXPECT_EQ(c.points, clouds[i]);
      EXPECT_NEAR(s.frames[i].time, times[i], positions_only ? 1e-6 : 1e-9);
      EXPECT_NEAR(s.frames[i].pose.translation().x(), poses[i].translation().x(), 1e-9);
      EXPECT_NEAR(s.frames[i].pose.translation().y(), poses[i].translation().y(), 1e-9);
      if (!positions_only) EXPECT_TRUE(s.frames[i].pose.isApprox(poses[i], 1e-9));
    }
    const DatasetManifest m = s.toManifest();
    ASSERT_EQ(m.entries.size(), 4u);
    EXPECT_EQ(m.entries[2].has_orientation, !positions_only);
    EXPECT_EQ(m.entries[2].run, toString(layout));
  }
}

TEST(Layouts, CloudsCarryTheFieldsTheirEncodingHolds) {
  TempDir tmp;
  const PointMatrix pts = (PointMatrix(2, 3) << 1, 2, 3, 4, 5, 6).finished();
  const std::vector<float> intensity = {7.5f, 8.25f};
  const std::vector<std::uint8_t> label = {3, 4};
  io::PcdPointFields fields;
  fields.intensity = &intensity;
  // A sequence's PCD takes every field; the PCD reader reads its x y z.
  SequenceWriter writer(tmp / "seq", SequenceLayout::kSequence);
  fields.label = &label;
  const std::string pcd = writer.add(pts, poseAt(1, 2, 0.3), 5.0, fields);
  writer.finish();
  EXPECT_EQ(readSequence(tmp / "seq", SequenceLayout::kSequence).loadFrame(0).points, pts);
  EXPECT_NE(io::readFile(pcd).find("FIELDS x y z intensity label\n"), std::string::npos);
  // KITTI .bin records: x y z intensity.
  fields.label = nullptr;
  writeCloud(tmp / "a.bin", pts, CloudEncoding::kFloat32XYZI, fields);
  const std::string bytes = io::readFile(tmp / "a.bin");
  ASSERT_EQ(bytes.size(), 2u * 16u);
  float i1;
  std::memcpy(&i1, bytes.data() + 16 + 12, sizeof i1);
  EXPECT_EQ(i1, 8.25f);
  EXPECT_EQ(loadCloud(tmp / "a.bin", CloudEncoding::kFloat32XYZI).points, pts);
  // Fields an encoding cannot hold are refused, not dropped.
  fields.label = &label;
  EXPECT_THROW(writeCloud(tmp / "b.bin", pts, CloudEncoding::kFloat32XYZI, fields), InvalidInputError);
  fields.label = nullptr;
  EXPECT_THROW(writeCloud(tmp / "c.bin", pts, CloudEncoding::kFloat64XYZ, fields), InvalidInputError);
}

TEST(Layouts, KittiCalibrationTurnsCameraPosesIntoVelodynePoses) {
  TempDir tmp;
  SequenceWriter writer(tmp.path(), SequenceLayout::kKitti);
  const Eigen::Isometry3d cam = poseAt(5.0, 2.0, 0.7);
  writer.add(PointMatrix::Zero(3, 3), cam, 0.0);
  writer.finish();
  // Tr: velodyne -> camera 0 (the KITTI convention: z forward, x right, y down).
  Eigen::Isometry3d tr = Eigen::Isometry3d::Identity();
  tr.linear() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  tr.translation() << -0.01, -0.07, -0.27;
  std::ostringstream calib;
  calib.precision(17);
  calib << "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr:";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) calib << " " << tr.matrix()(r, c);
  io::writeFileAtomically(tmp / "calib.txt", calib.str() + "\n");
  const Sequence s = readSequence(tmp.path(), SequenceLayout::kKitti);
  EXPECT_TRUE(s.frames[0].pose.isApprox(tr.inverse() * cam * tr, 1e-12));
}

TEST(Layouts, WildPlacesMatchesCloudsToPosesByTime) {
  TempDir tmp;
  fs::create_directories(tmp / "run/Clouds");
  const PointMatrix pts = PointMatrix::Ones(5, 3);
  io::writePointsPCD(tmp / "run/Clouds/1620000001.500000.pcd", pts);
  io::writePointsPCD(tmp / "run/Clouds/1620000002.000000.pcd", pts);
  io::writePointsPCD(tmp / "run/Clouds/1620000009.000000.pcd", pts);  // no pose: skipped
  io::writeFileAtomically(tmp / "run/poses_aligned.csv",
                          "timestamp,x,y,z,qx,qy,qz,qw\n1620000001.5,1,2,3,0,0,0.7071067811865476,0.7071067811865476\n"
                          "1620000002.0004,4,5,6,0,0,0,1\n");
  const Sequence s = readSequence(tmp / "run", SequenceLayout::kWildPlaces);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(fs::path(s.frames[1].file).filename(), "1620000002.000000.pcd");
  EXPECT_NEAR(s.frames[0].pose.linear()(1, 0), 1.0, 1e-12);  // 90 degrees of yaw
  EXPECT_EQ(s.frames[1].pose.translation(), Eigen::Vector3d(4, 5, 6));
  // A pose without a cloud, and a header without the needed columns, are errors that name the file.
  io::writeFileAtomically(tmp / "run/poses_aligned.csv", "timestamp,x,y,z\n1620000005,1,2,3\n");
  EXPECT_THROW(readSequence(tmp / "run", SequenceLayout::kWildPlaces), InvalidInputError);
  io::writeFileAtomically(tmp / "run/poses_aligned.csv", "time,northing\n1,2\n");
  EXPECT_THROW(readSequence(tmp / "run", SequenceLayout::kWildPlaces), FormatError);
}

TEST(Layouts, ForestHoldsOneWildPlacesRunPerFolder) {
  TempDir tmp;
  for (const char* run : {"V-02", "aerial", "V-01"}) {
    SequenceWriter w(tmp / (std::string("Venman/") + run), SequenceLayout::kWildPlaces);
    w.add(PointMatrix::Ones(3, 3), poseAt(1, 2, 0), 100.0);
    w.add(PointMatrix::Ones(4, 3), poseAt(3, 4, 0), 101.0);
    w.finish();
  }
  fs::create_directories(tmp / "Venman/notes");  // no Clouds folder: not a run
  const auto runs = readForest(tmp / "Venman");
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(runs[0].name, "Venman/V-01");
  EXPECT_EQ(runs[2].name, "Venman/aerial");
  EXPECT_EQ(runs[1].size(), 2u);
}

TEST(Layouts, MulRanSampleIsASequence) {
  PCL_HFL_REQUIRE_SHARED("data/mulran_riverside02_part1/optimized_poses.txt");
  LayoutOptions o;
  o.poses_file = "optimized_poses.txt";
  const Sequence s = readSequence(pcl_hfl_test::sharedDir() + "/data/mulran_riverside02_part1", SequenceLayout::kSequence, o);
  ASSERT_EQ(s.size(), 281u);
  EXPECT_DOUBLE_EQ(s.frames[0].time, 1565943695.2280283);
  EXPECT_DOUBLE_EQ(s.frames[1].pose.translation().x(), -1.9494);
  EXPECT_GT(s.loadFrame(0).points.rows(), 10000);
  EXPECT_THROW(readSequence(pcl_hfl_test::sharedDir() + "/data/mulran_riverside02_part1", SequenceLayout::kSequence),
               IOError);  // poses.txt is not there
}

TEST(Manifest, PosesAndTimesRoundTripThroughTheCsv) {
  TempDir tmp;
  DatasetManifest m;
  for (int i = 0; i < 3; ++i) {
    ManifestEntry e;
    e.file = tmp / (std::to_string(i) + ".pcd");
    e.x = 1.5 * i;
    e.y = -2.25;
    e.z = 0.125;
    e.has_z = true;
    e.time = 1565943695.2280283 + i;
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3 * i + 0.1, Eigen::Vector3d(1, 2, 3).normalized()));
    e.qx = q.x(); e.qy = q.y(); e.qz = q.z(); e.qw = q.w();
    e.has_orientation = i != 1;
    m.entries.push_back(e);
  }
  m.writeCsv(tmp / "m.csv");
  const DatasetManifest r = DatasetManifest::fromCsv(tmp / "m.csv");
  ASSERT_EQ(r.entries.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r.entries[i].time, m.entries[i].time);
    EXPECT_EQ(r.entries[i].has_orientation, m.entries[i].has_orientation);
    if (!m.entries[i].has_orientation) continue;
    EXPECT_NEAR(r.entries[i].qx, m.entries[i].qx, 1e-11);
    EXPECT_NEAR(r.entries[i].qw, m.entries[i].qw, 1e-11);
  }
  io::writeFileAtomically(tmp / "bad.csv", "file,x,y,qx,qy\na.pcd,1,2,0,0\n");
  EXPECT_THROW(DatasetManifest::fromCsv(tmp / "bad.csv"), FormatError);
}

// ---- regions and splits ---------------------------------------------------------------------------------------

TEST(Regions, ContainmentAndDistancesByHand) {
  const Region box = Region::parse("box,0,0,10,5");
  EXPECT_TRUE(box.contains(0, 0));
  EXPECT_TRUE(box.contains(10, 5));
  EXPECT_FALSE(box.contains(10.01, 1));
  EXPECT_DOUBLE_EQ(box.distance(13, 9), 5.0);  // (3, 4) from the corner
  EXPECT_DOUBLE_EQ(box.distance(5, -2), 2.0);
  // An L-shaped (concave) polygon: the notch at (7, 7) is outside, 2 from the inner corner... edges.
  const Region l = Region::parse("polygon,0,0,10,0,10,4,4,4,4,10,0,10");
  EXPECT_TRUE(l.contains(2, 8));
  EXPECT_TRUE(l.contains(8, 2));
  EXPECT_FALSE(l.contains(7, 7));
  EXPECT_DOUBLE_EQ(l.distance(7, 7), 3.0);
  const Region c = Region::parse("circle,1,1,2");
  EXPECT_TRUE(c.contains(2, 2));
  EXPECT_DOUBLE_EQ(c.distance(1, 6), 3.0);
  EXPECT_TRUE(c.overlapsDisc(1, 6, 3.0));
  EXPECT_EQ(Region::parse(l.toString()).distance(7, 7), 3.0);
  EXPECT_EQ(box.bounds(), Eigen::Vector4d(0, 0, 10, 5));
  for (const char* bad : {"box,1,1,0,5", "box,1,2,3", "circle,0,0,-1", "polygon,0,0,1,1", "hexagon,1", "box,a,0,1,1"})
    EXPECT_THROW(Region::parse(bad), InvalidInputError) << bad;
}

TEST(Regions, SplitKeepsTrainingCloudsAwayFromTestRegions) {
  // Ground runs g1, g2 and an aerial run along x = 0..200 every 10 m; test box x in [80, 120]; val box [160, 180].
  std::vector<ManifestEntry> entries;
  for (const char* run : {"g1", "g2", "aerial"})
    for (int x = 0; x <= 200; x += 10) {
      ManifestEntry e;
      e.file = std::string(run) + "/" + std::to_string(x) + ".pcd";
      e.x = x;
      e.run = run;
      entries.push_back(e);
    }
  SplitOptions o;
  o.test_regions = {Region::box(80, -10, 120, 10)};
  o.val_regions = {Region::box(160, -10, 180, 10)};
  o.buffer = 30.0;
  o.database_runs = {"aerial"};
  o.database_inside_regions = false;
  const DatasetSplit s = splitByRegions(entries, o);
  // Queries: ground clouds at x = 80..120 (5 per run). Database: all 21 aerial clouds.
  EXPECT_EQ(s.queries.size(), 10u);
  EXPECT_EQ(s.database.size(), 21u);
  for (const auto& q : s.queries) EXPECT_NE(q.run, "aerial");
  // Training: x <= 40 (x = 50 is 30 m from the test box: excluded, the buffer is inclusive) and none near either
  // box: x in {0..40} (5) per run; x = 200 is 20 m from the val box. Val: x = 160..180 (3 per run), not near test.
  EXPECT_EQ(s.train.size(), 3u * 5u);
  EXPECT_EQ(s.val.size(), 3u * 3u);
  EXPECT_EQ(s.excluded, 63u - 15u - 9u);
  for (const auto& t : s.train) EXPECT_LT(t.x, 50.0);
  // Oxford style: every run is database and query, inside the test regions only.
  SplitOptions ox;
  ox.test_regions = o.test_regions;
  const DatasetSplit s2 = splitByRegions(entries, ox);
  EXPECT_EQ(s2.database.size(), 15u);
  EXPECT_EQ(s2.queries.size(), 15u);
}

// ---- map tiling -------------------------------------------------------------------------------------------------

TEST(TiledMap, RetilingStreamsTheMapAndKeepsEveryPoint) {
  TempDir tmp;
  // Two files in UTM-sized coordinates, one binary and one ascii; 50 m tiles; spills after 500 points.
  const World w(120, 90, 512000.0, 6950000.0);
  std::vector<Eigen::Vector3d> a(w.points.begin(), w.points.begin() + w.points.size() / 2), b(w.points.begin() + w.points.size() / 2, w.points.end());
  {
    std::ofstream out(tmp / "a.pcd");
    out << "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << a.size()
        << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << a.size() << "\nDATA binary\n";
    for (const auto& p : a) out.write(reinterpret_cast<const char*>(p.data()), 24);
    std::ofstream asc(tmp / "b.pcd");
    asc.precision(12);
    asc << "VERSION 0.7\nFIELDS intensity x y z\nSIZE 4 8 8 8\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH " << b.size()
        << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << b.size() << "\nDATA ascii\n";
    for (const auto& p : b) asc << "7 " << p.x() << " " << p.y() << " " << p.z() << "\n";
  }
  const TiledMap map = retileMap({tmp / "a.pcd", tmp / "b.pcd"}, tmp / "tiles", 50.0, 500);
  EXPECT_EQ(map.tiles.size(), 3u * 2u);  // 120 x 90 m from a rounded origin: 3 x 2 tiles of 50 m
  const TiledMap listed = TiledMap::readTilesCsv(tmp / "tiles/tiles.csv");
  ASSERT_EQ(listed.tiles.size(), map.tiles.size());
  std::size_t total = 0;
  double worst = 0.0;
  for (const auto& t : listed.tiles) {
    const io::LoadedCloud c = io::loadPointsPCD(t.file);
    total += static_cast<std::size_t>(c.points.rows());
    for (Eigen::Index i = 0; i < c.points.rows(); ++i) {
      const Eigen::Vector3d p = c.points.row(i).transpose().cast<double>() + t.origin + c.origin;
      EXPECT_TRUE(p.x() >= t.xmin && p.x() < t.xmax && p.y() >= t.ymin && p.y() < t.ymax);
      worst = std::max(worst, w.nearest(p));
    }
  }
  EXPECT_EQ(total, w.points.size());
  EXPECT_LT(worst, 1e-3);  // float32 relative to the origin, not to UTM zero
  for (const auto& e : fs::directory_iterator(tmp / "tiles"))
    EXPECT_NE(e.path().filename().string().rfind(".spill_", 0), 0u) << "spill files must be removed";
}

// ---- submaps ------------------------------------------------------------------------------------------------------

SubmapProcessing testProcessing() {
  SubmapProcessing p;
  p.min_points = 300;  // small synthetic forests
  return p;
}

TEST(Submaps, PipelineDropsSmallCloudsAtEachCount) {
  SubmapProcessing p = testProcessing();
  SubmapStatus s;
  EXPECT_EQ(processSubmap(PointMatrix(), p, &s).rows(), 0);
  EXPECT_EQ(s, SubmapStatus::kEmpty);
  const World w(60, 60);
  const PointMatrix local = scanAt(w, Eigen::Isometry3d(Eigen::Translation3d(30, 30, 0)), 40.0);
  // The counts after CSF and after the voxels, then a minimum between them and one above both.
  p.min_points = 0;
  p.voxel_size = 0.0;
  const auto after_csf = processSubmap(local, p, &s).rows();
  p.voxel_size = 0.8;
  const auto after_voxels = processSubmap(local, p, &s).rows();
  ASSERT_LT(after_voxels, after_csf);
  p.min_points = static_cast<std::size_t>(after_csf) + 1;
  processSubmap(local, p, &s);
  EXPECT_EQ(s, SubmapStatus::kTooFewAfterGround);
  p.min_points = static_cast<std::size_t>(after_voxels) + 1;
  processSubmap(local, p, &s);
  EXPECT_EQ(s, SubmapStatus::kTooFewAfterVoxels);
  p.min_points = static_cast<std::size_t>(after_voxels);
  const PointMatrix kept = processSubmap(local, p, &s);
  EXPECT_EQ(s, SubmapStatus::kWritten);
  EXPECT_EQ(kept.rows(), after_voxels);
  // Ground removed: what is left stands above the ground; all within 30 m horizontally.
  std::size_t above = 0;
  for (Eigen::Index i = 0; i < kept.rows(); ++i) {
    EXPECT_LE(std::hypot(kept(i, 0), kept(i, 1)), 30.0 + 1e-4);
    above += kept(i, 2) - World::ground(kept(i, 0) + 30, kept(i, 1) + 30) > 0.4;
  }
  EXPECT_GT(above, kept.rows() * 95 / 100);
  p.pointnetvlad_normalize = true;
  const PointMatrix normalized = processSubmap(local, p, &s);
  EXPECT_LE(normalized.cwiseAbs().maxCoeff(), 1.0f);
}

TEST(Submaps, GroundSubmapsFromASyntheticDrive) {
  TempDir tmp;
  const World w(220, 200);
  const std::string seq_dir = writeDrive(w, tmp / "drive", SequenceLayout::kSequence, 41);
  const Sequence seq = readSequence(seq_dir, SequenceLayout::kSequence);
  SubmapGenerator::Options cfg;
  cfg.processing = testProcessing();
  cfg.processing.voxel_size = 0.0;  // points stay exact world points: checked below
  cfg.output_dir = tmp / "out";
  cfg.batch = 3;
  GroundSampling g;  // 0.5 Hz over 20 s of 2 Hz frames: t = 0, 2, ..., 20 -> 11 samples, 3 frames each
  std::size_t calls = 0;
  SubmapGenerator gen(cfg);
  gen.setProgressCallback([&](std::size_t done, std::size_t total) {
    ++calls;
    EXPECT_LE(done, total);
  });
  const SubmapReport r = gen.generateGround(seq, g);
  EXPECT_EQ(r.planned, 11u);
  EXPECT_EQ(r.written, 11u);
  EXPECT_EQ(calls, 4u);  // batches of 3
  // Windows of frames 4k-1..4k+1: frames 4k+2 are never needed, the others are read once each.
  EXPECT_EQ(r.inputs_loaded, 31u);
  std::size_t total = 0, largest = 0;
  for (std::size_t i = 0; i < seq.size(); ++i) {
    const auto n = static_cast<std::size_t>(seq.loadFrame(i).points.rows());
    total += n;
    largest = std::max(largest, n);
  }
  EXPECT_LE(r.peak_points_held, 9 * largest);  // one batch: 3 samples x 3 frames
  EXPECT_LT(r.peak_points_held, total / 3);
  const DatasetManifest m = DatasetManifest::fromCsv(tmp / "out/submaps.csv");
  ASSERT_EQ(m.entries.size(), 11u);
  for (std::size_t k = 0; k < m.entries.size(); ++k) {
    const ManifestEntry& e = m.entries[k];
    const SequenceFrame& f = seq.frames[4 * k];  // sample k is frame 4k (t = 2k s)
    EXPECT_EQ(e.time, f.time);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::Quaterniond(e.qw, e.qx, e.qy, e.qz).normalized().toRotationMatrix();
    pose.translation() = Eigen::Vector3d(e.x, e.y, e.z);
    EXPECT_TRUE(pose.isApprox(f.pose, 1e-9)) << k;
    // Every point, carried back to the map by the submap pose, is a world point above the ground.
    const io::LoadedCloud c = io::loadPointsPCD(e.file);
    double worst = 0.0;
    for (Eigen::Index i = 0; i < c.points.rows(); ++i) {
      EXPECT_LE(std::hypot(c.points(i, 0), c.points(i, 1)), 30.0 + 1e-4);
      worst = std::max(worst, w.nearest(pose * c.points.row(i).transpose().cast<double>()));
    }
    EXPECT_LT(worst, 1e-3) << k;
  }
  // Every 10 m of trajectory instead: frames 0, 10, 20, 30, 40 (1.02 m per frame).
  g.every_metres = 10.0;
  cfg.output_dir = tmp / "out10";
  EXPECT_EQ(SubmapGenerator(cfg).generateGround(seq, g).planned, 5u);
  // Scans without times cannot be sampled by rate.
  Sequence untimed = seq;
  for (auto& f : untimed.frames) f.time = NAN;
  g.every_metres = 0.0;
  EXPECT_THROW(SubmapGenerator(cfg).generateGround(untimed, g), InvalidInputError);
  g.every_frame = true;
  g.window_frames = 1;
  cfg.output_dir = tmp / "untimed";
  EXPECT_EQ(SubmapGenerator(cfg).generateGround(untimed, g).planned, 41u);
}

TEST(Submaps, ResumeKeepsFinishedSubmapsAndRedoesBrokenOnes) {
  TempDir tmp;
  const World w(200, 200);
  const Sequence seq = readSequence(writeDrive(w, tmp / "drive", SequenceLayout::kSequence, 21), SequenceLayout::kSequence);
  SubmapGenerator::Options cfg;
  cfg.processing = testProcessing();
  cfg.output_dir = tmp / "out";
  GroundSampling g;
  const SubmapReport first = SubmapGenerator(cfg).generateGround(seq, g);
  ASSERT_EQ(first.written, 6u);
  const std::string manifest = io::readFile(tmp / "out/submaps.csv");
  // A truncated cloud (as no atomic writer leaves, but a copy could) and a missing one are redone.
  const std::string broken = tmp / "out/clouds/000002.pcd";
  const std::string bytes = io::readFile(broken);
  { std::ofstream(broken, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() / 2); }
  fs::remove(tmp / "out/clouds/000004.pcd");
  const auto untouched = fs::last_write_time(tmp / "out/clouds/000001.pcd");
  cfg.resume = true;
  const SubmapReport second = SubmapGenerator(cfg).generateGround(seq, g);
  EXPECT_EQ(second.existing, 4u);
  EXPECT_EQ(second.written, 2u);
  EXPECT_EQ(fs::last_write_time(tmp / "out/clouds/000001.pcd"), untouched);
  EXPECT_EQ(io::readFile(tmp / "out/submaps.csv"), manifest);
  EXPECT_EQ(io::readFile(broken), bytes);
}

TEST(Submaps, AerialGridOverATiledMapFarLargerRegion) {
  TempDir tmp;
  const World w(200, 300, 3000.0, -1000.0);
  writeWorldPcd(w, tmp / "map.pcd");
  const TiledMap map = retileMap({tmp / "map.pcd"}, tmp / "tiles", 50.0);
  SubmapGenerator::Options cfg;
  cfg.processing = testProcessing();
  cfg.output_dir = tmp / "aerial";
  cfg.batch = 5;
  AerialGrid grid;
  grid.spacing = 25.0;
  // A region 100 km wide: only the centres near the 200 x 150 m of data are planned.
  grid.regions = {Region::box(-50000, -50000, 50000, 50000)};
  const SubmapReport r = SubmapGenerator(cfg).generateAerial(map, grid);
  // Centres every 25 m whose 30 m disc meets the data's tiles (x 3000..3200, y -1000..-700): x in [2975, 3225],
  // y in [-1025, -675] -> 11 x 15, less the four corners (35.4 m from the tiles' corners).
  EXPECT_EQ(r.planned, 11u * 15u - 4u);
  EXPECT_GT(r.written, 40u);
  EXPECT_EQ(r.inputs_loaded, map.tiles.size());  // each tile read once
  EXPECT_LT(r.peak_points_held, w.points.size());  // never the whole map at once
  const DatasetManifest m = DatasetManifest::fromCsv(tmp / "aerial/submaps.csv");
  ASSERT_EQ(m.entries.size(), r.written);
  for (const auto& e : m.entries) {
    EXPECT_EQ(std::fmod(e.x, 25.0), 0.0);
    EXPECT_EQ(e.z, 0.0);
    EXPECT_EQ(e.qw, 1.0);
    EXPECT_EQ(e.run, "aerial");
    const std::string name = fs::path(e.file).stem().string();
    EXPECT_EQ(name, "aerial_" + std::to_string(std::lround(e.x / 25)) + "_" + std::to_string(std::lround(e.y / 25)));
    const io::LoadedCloud c = io::loadPointsPCD(e.file);
    for (Eigen::Index i = 0; i < c.points.rows(); ++i) {
      ASSERT_LE(std::hypot(c.points(i, 0), c.points(i, 1)), 30.0 + 1e-4);
      // A voxel mean lies within a voxel diagonal of some world point.
      ASSERT_LT(w.nearest(Eigen::Vector3d(e.x + c.points(i, 0), e.y + c.points(i, 1), c.points(i, 2))), 0.8 * std::sqrt(3.0));
    }
  }
  // A region inside the data selects its centres only; no centre at all is an error.
  grid.regions = {Region::box(3050, -950, 3100, -900)};
  cfg.output_dir = tmp / "small";
  EXPECT_EQ(SubmapGenerator(cfg).generateAerial(map, grid).planned, 9u);
  grid.regions = {Region::box(0, 0, 10, 10)};
  EXPECT_THROW(SubmapGenerator(cfg).generateAerial(map, grid), InvalidInputError);
}

// The outputs of the submap pipeline, pinned by a digest of every kept point's float bits and of the statuses
// (computed with the PCL-filter pipeline of pcl_hfl 0.3 on x86-64): the filters may be reorganised, the points may not
// change. Six settings of processSubmap on one scan with non-finite rows added, then a ground and an aerial run.
std::string pointsDigest(const std::vector<std::pair<SubmapStatus, PointMatrix>>& outputs) {
  std::string bytes;
  for (const auto& o : outputs) {
    const auto status = static_cast<int>(o.first);
    const auto rows = static_cast<std::int64_t>(o.second.rows());
    bytes.append(reinterpret_cast<const char*>(&status), sizeof status);
    bytes.append(reinterpret_cast<const char*>(&rows), sizeof rows);
    bytes.append(reinterpret_cast<const char*>(o.second.data()), sizeof(float) * static_cast<std::size_t>(o.second.size()));
  }
  return io::digestHex(bytes);
}

std::string manifestDigest(const std::string& csv) {
  std::vector<std::pair<SubmapStatus, PointMatrix>> outputs;
  for (const auto& e : DatasetManifest::fromCsv(csv).entries)
    outputs.emplace_back(SubmapStatus::kWritten, io::loadPointsPCD(e.file).points);
  return pointsDigest(outputs);
}

TEST(Submaps, OutputsArePinned) {
  const World w(120, 120);
  PointMatrix scan = scanAt(w, poseAt(60, 60, 0.4, 0.02), 40.0);
  const Eigen::Index n = scan.rows();
  scan.conservativeResize(n + 3, 3);
  scan.row(n) << 1.0f, 2.0f, NAN;  // kept by the crop, skipped by every filter
  scan.row(n + 1) << NAN, 1.0f, 1.0f;
  scan.row(n + 2) << 1.0f, 2.0f, INFINITY;
  struct Setting {
    bool ground;
    double voxel;
    bool normalize;
  };
  std::vector<std::pair<SubmapStatus, PointMatrix>> outputs;
  for (const Setting& s : {Setting{true, 0.8, false}, Setting{true, 0.8, true}, Setting{false, 0.5, true},
                           Setting{false, 0.0, true}, Setting{true, 0.0, false}, Setting{false, 0.0, false}}) {
    SubmapProcessing p = testProcessing();
    p.remove_ground = s.ground;
    p.voxel_size = s.voxel;
    p.pointnetvlad_normalize = s.normalize;
    SubmapStatus status;
    PointMatrix kept = processSubmap(scan, p, &status);
    outputs.emplace_back(status, std::move(kept));
  }
  EXPECT_EQ(pointsDigest(outputs), "16e8718ea84a8cf5");

  TempDir tmp;
  const Sequence seq = readSequence(writeDrive(w, tmp / "drive", SequenceLayout::kSequence, 11), SequenceLayout::kSequence);
  SubmapGenerator::Options cfg;
  cfg.processing = testProcessing();
  cfg.output_dir = tmp / "ground";
  GroundSampling g;
  g.every_frame = true;
  g.window_frames = 1;
  ASSERT_EQ(SubmapGenerator(cfg).generateGround(seq, g).written, 11u);
  EXPECT_EQ(manifestDigest(tmp / "ground/submaps.csv"), "16e12fc2f547c663");

  writeWorldPcd(w, tmp / "map.pcd");
  const TiledMap map = retileMap({tmp / "map.pcd"}, tmp / "tiles", 50.0);
  cfg.output_dir = tmp / "aerial";
  cfg.processing.pointnetvlad_normalize = true;
  AerialGrid grid;
  grid.spacing = 30.0;
  const SubmapReport r = SubmapGenerator(cfg).generateAerial(map, grid);
  EXPECT_GT(r.written, 10u);
  EXPECT_EQ(manifestDigest(tmp / "aerial/submaps.csv"), "6e7b0ff817830fc4");
}

// ---- the real MulRan sequence -------------------------------------------------------------------------------------

TEST(Submaps, MulRanRiversideSubmaps) {
  PCL_HFL_REQUIRE_SHARED("data/mulran_riverside02_part1/optimized_poses.txt");
  TempDir tmp;
  LayoutOptions o;
  o.poses_file = "optimized_poses.txt";
  const Sequence seq = readSequence(pcl_hfl_test::sharedDir() + "/data/mulran_riverside02_part1", SequenceLayout::kSequence, o);
  GroundSampling g;
  g.every_metres = 40.0;
  g.window_frames = 2;
  // The expected samples, by the rule: a new sample once 40 m of path have passed since the last.
  std::vector<std::size_t> expected{0};
  double travelled = 0.0;
  for (std::size_t i = 1; i < seq.size(); ++i) {
    travelled += (seq.frames[i].pose.translation() - seq.frames[i - 1].pose.translation()).norm();
    if (travelled >= 40.0) {
      expected.push_back(i);
      travelled = 0.0;
    }
  }
  SubmapGenerator::Options cfg;
  cfg.output_dir = tmp / "rs";
  cfg.processing.voxel_size = 0.0;  // exact scan points, so the overlap check below is exact
  const SubmapReport r = SubmapGenerator(cfg).generateGround(seq, g);
  EXPECT_EQ(r.planned, expected.size());
  EXPECT_GT(expected.size(), 50u);
  EXPECT_EQ(r.written + r.too_few_after_ground + r.too_few_after_voxels + r.empty, r.planned);
  EXPECT_GT(r.written, r.planned / 2);  // ~13k-point scans, 5 aggregated: most keep 4096 points after CSF
  const DatasetManifest m = DatasetManifest::fromCsv(tmp / "rs/submaps.csv");
  ASSERT_EQ(m.entries.size(), r.written);
  for (const auto& e : m.entries) {
    const std::size_t k = std::stoul(fs::path(e.file).stem().string());
    const SequenceFrame& f = seq.frames[expected.at(k)];
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::Quaterniond(e.qw, e.qx, e.qy, e.qz).normalized().toRotationMatrix();
    pose.translation() << e.x, e.y, e.z;
    EXPECT_TRUE(pose.isApprox(f.pose, 1e-9));
    EXPECT_EQ(e.time, f.time);
    // Back in the map by its pose, the submap lies on the original scans of its window.
    pcl::PointCloud<pcl::PointXYZ>::Ptr scans(new pcl::PointCloud<pcl::PointXYZ>);
    const std::size_t i = expected.at(k);
    for (std::size_t j = i >= 2 ? i - 2 : 0; j <= std::min(seq.size() - 1, i + 2); ++j) {
      const io::LoadedCloud c = seq.loadFrame(j);
      for (Eigen::Index p = 0; p < c.points.rows(); ++p) {
        const Eigen::Vector3d q = f.pose.inverse() * seq.frames[j].pose * c.points.row(p).transpose().cast<double>();
        scans->push_back(pcl::PointXYZ(float(q.x()), float(q.y()), float(q.z())));
      }
    }
    pcl::KdTreeFLANN<pcl::PointXYZ> tree;
    tree.setInputCloud(scans);
    const io::LoadedCloud sub = io::loadPointsPCD(e.file);
    ASSERT_GE(sub.points.rows(), 4096);
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    for (Eigen::Index p = 0; p < sub.points.rows(); p += 7) {
      ASSERT_LE(std::hypot(sub.points(p, 0), sub.points(p, 1)), 30.0 + 1e-4);
      tree.nearestKSearch(pcl::PointXYZ(sub.points(p, 0), sub.points(p, 1), sub.points(p, 2)), 1, idx, d2);
      ASSERT_LT(d2[0], 1e-6f);
    }
  }
}

}  // namespace
