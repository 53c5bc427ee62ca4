// SPDX-License-Identifier: BSD-3-Clause
// ROS recordings -> sequences: the PointCloud2 decoder on every field layout (synthetic clouds), the message decoders'
// refusals, pose interpolation and /tf chaining, and `pcl_hfl_dataset import rosbag` end to end on bags written by
// test/make_bags.py (ROS 1 through python3-rosbag; ROS 2 as sqlite3 + CDR) from the first 30 scans of the shared HKU
// Livox loop, compared with the source sequence; every bad input with its one-line message.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/bags/bag_import.h>
#include <pcl_hfl/bags/bag_reader.h>
#include <pcl_hfl/bags/point_cloud2.h>
#include <pcl_hfl/bags/transform_buffer.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "test_support.h"

using namespace pcl_hfl;
using namespace pcl_hfl::bags;
using pcl_hfl_test::TempDir;
namespace fs = std::filesystem;

namespace {

// ---- synthetic PointCloud2 -------------------------------------------------------------------------------------

// Builds a PointCloud2 record by record: put() writes a value of a field's type at its offset in the byte order.
struct CloudBuilder {
  PointCloud2 c;
  explicit CloudBuilder(std::uint32_t width, std::uint32_t height, std::uint32_t point_step, bool big = false,
                        std::uint32_t row_step = 0) {
    c.width = width;
    c.height = height;
    c.point_step = point_step;
    c.row_step = row_step ? row_step : width * point_step;
    c.is_bigendian = big;
    c.stamp_ns = 1700000000LL * 1000000000LL + 250000000LL;
    c.data.assign(static_cast<std::size_t>(c.row_step) * height, 0xAB);  // padding bytes are not zeros
  }
  void field(const std::string& name, std::uint32_t offset, std::uint8_t datatype) {
    c.fields.push_back({name, offset, datatype, 1});
  }
  template <typename T>
  void put(std::uint32_t row, std::uint32_t col, const std::string& name, T v) {
    const auto f = std::find_if(c.fields.begin(), c.fields.end(), [&](const PointField& x) { return x.name == name; });
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (c.is_bigendian) std::reverse(b, b + sizeof(T));
    std::memcpy(c.data.data() + row * c.row_step + col * c.point_step + f->offset, b, sizeof(T));
  }
};

TEST(PointCloud2, Float32XyzIntensityPacked) {
  CloudBuilder b(3, 1, 16);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("intensity", 12, 7);
  for (std::uint32_t i = 0; i < 3; ++i) {
    b.put(0, i, "x", 1.5f * i), b.put(0, i, "y", -2.0f - i), b.put(0, i, "z", 0.25f), b.put(0, i, "intensity", 10.0f + i);
  }
  const DecodedCloud d = decodePointCloud2(b.c);
  ASSERT_EQ(d.points.rows(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(d.points(i, 0), 1.5f * i);
    EXPECT_EQ(d.points(i, 1), -2.0f - i);
    EXPECT_EQ(d.points(i, 2), 0.25f);
    EXPECT_EQ(d.intensity[static_cast<std::size_t>(i)], 10.0f + i);
  }
  EXPECT_TRUE(d.time.empty());
  EXPECT_TRUE(d.ring.empty());
}

TEST(PointCloud2, Float64XyzInAPaddedRecord) {
  CloudBuilder b(2, 1, 40);  // 3 doubles at 8, 16, 24 and 16 bytes of padding around them
  b.field("x", 8, 8), b.field("y", 16, 8), b.field("z", 24, 8);
  b.put(0, 0, "x", 123456.125), b.put(0, 0, "y", -0.5), b.put(0, 0, "z", 1e-3);
  b.put(0, 1, "x", 1.0), b.put(0, 1, "y", 2.0), b.put(0, 1, "z", 3.0);
  const DecodedCloud d = decodePointCloud2(b.c);
  ASSERT_EQ(d.points.rows(), 2);
  EXPECT_EQ(d.points(0, 0), 123456.125f);
  EXPECT_EQ(d.points(0, 1), -0.5f);
  EXPECT_EQ(d.points(0, 2), static_cast<float>(1e-3));
  EXPECT_EQ(d.points(1, 2), 3.0f);
}

TEST(PointCloud2, BigEndianGivesTheSameValues) {
  for (const bool big : {false, true}) {
    CloudBuilder b(2, 1, 20, big);
    b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("intensity", 12, 4), b.field("t", 16, 6);
    b.put(0, 0, "x", 3.25f), b.put(0, 0, "y", -7.0f), b.put(0, 0, "z", 0.125f);
    b.put(0, 0, "intensity", std::uint16_t(513)), b.put(0, 0, "t", std::uint32_t(2500000));
    b.put(0, 1, "x", 1.0f), b.put(0, 1, "y", 1.0f), b.put(0, 1, "z", 1.0f);
    b.put(0, 1, "intensity", std::uint16_t(2)), b.put(0, 1, "t", std::uint32_t(0));
    const DecodedCloud d = decodePointCloud2(b.c);
    ASSERT_EQ(d.points.rows(), 2) << big;
    EXPECT_EQ(d.points(0, 0), 3.25f) << big;
    EXPECT_EQ(d.points(0, 1), -7.0f) << big;
    EXPECT_EQ(d.intensity[0], 513.0f) << big;
    EXPECT_FLOAT_EQ(d.time[0], 0.0025f) << big;
  }
}

TEST(PointCloud2, OrganisedCloudDropsNaNPointsAndKeepsTheirFieldsAligned) {
  // 3 x 4, rows padded to 40 bytes (row_step > width * point_step), two NaN returns.
  CloudBuilder b(3, 4, 12 + 4, false, 3 * 16 + 8);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("intensity", 12, 7);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::uint32_t r = 0; r < 4; ++r)
    for (std::uint32_t c = 0; c < 3; ++c) {
      const bool hole = (r == 1 && c == 1) || (r == 3 && c == 0);
      b.put(r, c, "x", hole ? nan : float(r)), b.put(r, c, "y", float(c)), b.put(r, c, "z", 1.0f);
      b.put(r, c, "intensity", float(10 * r + c));
    }
  const DecodedCloud d = decodePointCloud2(b.c);
  EXPECT_EQ(d.num_in_message, 12u);
  EXPECT_EQ(d.num_non_finite, 2u);
  ASSERT_EQ(d.points.rows(), 10);
  ASSERT_EQ(d.intensity.size(), 10u);
  for (Eigen::Index i = 0; i < d.points.rows(); ++i)
    EXPECT_EQ(d.intensity[static_cast<std::size_t>(i)], 10 * d.points(i, 0) + d.points(i, 1)) << i;
  EXPECT_EQ(d.points(4, 0), 1.0f);  // row 1: (1,0) then (1,2)
  EXPECT_EQ(d.points(4, 1), 2.0f);
}

TEST(PointCloud2, LivoxLayoutAbsoluteNanosecondTimesAndLines) {
  // livox_ros_driver2: x y z intensity (float32), tag line (uint8), timestamp (float64, absolute ns); 26 bytes.
  CloudBuilder b(2, 1, 26);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("intensity", 12, 7);
  b.field("tag", 16, 2), b.field("line", 17, 2), b.field("timestamp", 18, 8);
  const double stamp_ns = static_cast<double>(b.c.stamp_ns);
  for (std::uint32_t i = 0; i < 2; ++i) {
    b.put(0, i, "x", 5.0f + i), b.put(0, i, "y", 0.0f), b.put(0, i, "z", 0.0f), b.put(0, i, "intensity", 40.0f);
    b.put(0, i, "tag", std::uint8_t(16)), b.put(0, i, "line", std::uint8_t(i + 3));
    b.put(0, i, "timestamp", stamp_ns + 1e6 * (i + 1));  // 1 ms and 2 ms after the stamp
  }
  const DecodedCloud d = decodePointCloud2(b.c);
  ASSERT_EQ(d.time.size(), 2u);
  EXPECT_NEAR(d.time[0], 0.001, 1e-6);
  EXPECT_NEAR(d.time[1], 0.002, 1e-6);
  ASSERT_EQ(d.ring.size(), 2u);
  EXPECT_EQ(d.ring[0], 3);
  EXPECT_EQ(d.ring[1], 4);
  EXPECT_EQ(d.intensity[1], 40.0f);
}

TEST(PointCloud2, OusterLayoutNanosecondOffsetsReflectivityAndRing) {
  // ouster_ros: x y z (float32, padded to 16), intensity? no: t (uint32 ns), reflectivity (uint16), ring (uint16),
  // ambient (uint16), range (uint32); point_step 48.
  CloudBuilder b(2, 2, 48);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("t", 20, 6), b.field("reflectivity", 24, 4);
  b.field("ring", 26, 4), b.field("ambient", 28, 4), b.field("range", 32, 6);
  for (std::uint32_t r = 0; r < 2; ++r)
    for (std::uint32_t c = 0; c < 2; ++c) {
      b.put(r, c, "x", 1.0f + c), b.put(r, c, "y", 2.0f), b.put(r, c, "z", 0.5f * r);
      b.put(r, c, "t", std::uint32_t(c * 50000000)), b.put(r, c, "reflectivity", std::uint16_t(100 + r));
      b.put(r, c, "ring", std::uint16_t(r)), b.put(r, c, "range", std::uint32_t(2236));
    }
  const DecodedCloud d = decodePointCloud2(b.c);
  ASSERT_EQ(d.points.rows(), 4);
  EXPECT_EQ(d.time, (std::vector<float>{0.0f, 0.05f, 0.0f, 0.05f}));
  EXPECT_EQ(d.intensity, (std::vector<float>{100, 100, 101, 101}));
  EXPECT_EQ(d.ring, (std::vector<std::uint8_t>{0, 0, 1, 1}));
  EXPECT_EQ(d.points(3, 2), 0.5f);
}

TEST(PointCloud2, VelodyneLayoutFloatSecondsAndWideRingsAreNotLabels) {
  CloudBuilder b(2, 1, 22);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7), b.field("intensity", 12, 7), b.field("ring", 16, 4),
      b.field("time", 18, 7);
  b.put(0, 0, "ring", std::uint16_t(3)), b.put(0, 0, "time", -0.05f);
  b.put(0, 1, "ring", std::uint16_t(300)), b.put(0, 1, "time", 0.0f);  // 300 fits no uint8 label
  const DecodedCloud d = decodePointCloud2(b.c);
  EXPECT_EQ(d.time, (std::vector<float>{-0.05f, 0.0f}));
  EXPECT_TRUE(d.ring.empty());
  EXPECT_EQ(d.pcdFields().label, nullptr);
  EXPECT_NE(d.pcdFields().time, nullptr);
}

void expectFormatError(const PointCloud2& c, const std::string& fragment) {
  try {
    decodePointCloud2(c);
    ADD_FAILURE() << "no error; expected " << fragment;
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(PointCloud2, BadLayoutsAreRefusedWithWhatIsWrong) {
  CloudBuilder b(4, 2, 12);
  b.field("x", 0, 7), b.field("y", 4, 7), b.field("z", 8, 7);
  PointCloud2 short_data = b.c;
  short_data.data.resize(4 * 2 * 12 - 1);
  expectFormatError(short_data, "data holds 95 bytes, width 4 x height 2 x point_step 12 needs 96");
  PointCloud2 no_z = b.c;
  no_z.fields.pop_back();
  expectFormatError(no_z, "no x, y and z fields (fields: x y)");
  PointCloud2 ints = b.c;
  ints.fields[1].datatype = 3;
  expectFormatError(ints, "'y' is of datatype 3");
  PointCloud2 outside = b.c;
  outside.fields[2].offset = 10;
  expectFormatError(outside, "field 'z' at offset 10 lies outside its 12-byte point_step");
  PointCloud2 rows = b.c;
  rows.row_step = 40;
  expectFormatError(rows, "row_step 40 is shorter than width 4 x point_step 12");
}

// ---- message decoders --------------------------------------------------------------------------------------------

TEST(RosMessages, CdrEncapsulationAndTruncationAreRefused) {
  const std::vector<std::uint8_t> xcdr_pl = {0x00, 0x03, 0, 0, 1, 0, 0, 0};
  EXPECT_THROW(decodeOdometry(xcdr_pl.data(), xcdr_pl.size(), Serialization::kCdr), FormatError);
  // Odometry: header (stamp, "m"), child "b", then 3 of the pose's 7 doubles (after padding to 8).
  std::vector<std::uint8_t> cut = {0x00, 0x01, 0, 0, 7, 0, 0, 0, 9, 0, 0, 0, 2, 0, 0, 0, 'm', 0, 0, 0, 2, 0, 0, 0, 'b', 0};
  cut.resize(cut.size() + 2 + 24, 0);
  try {
    decodeOdometry(cut.data(), cut.size(), Serialization::kCdr);
    ADD_FAILURE() << "no error";
  } catch (const FormatError& e) {
    EXPECT_EQ(std::string(e.what()), "nav_msgs/Odometry message is truncated (52 bytes)");
  }
  const std::vector<std::uint8_t> claim = {0x00, 0x01, 0, 0, 1, 0, 0, 0, 2, 0};
  try {
    decodeTfMessage(claim.data(), claim.size(), Serialization::kCdr);
    ADD_FAILURE() << "no error";
  } catch (const FormatError& e) {
    EXPECT_EQ(std::string(e.what()), "tf2_msgs/TFMessage message claims 1 transforms beyond its 10 bytes");
  }
  // A ROS 1 PointCloud2 whose data length claims more than the message holds.
  std::vector<std::uint8_t> ros1(4 + 8 + 4 + 8 + 4 + 1 + 8, 0);
  ros1[4 + 8 + 4 + 8 + 4 + 1 + 8 - 4] = 0xff;  // the data length's low byte... of a claim beyond the end
  EXPECT_THROW(decodePointCloud2Message(ros1.data(), ros1.size(), Serialization::kRos1), FormatError);
  EXPECT_EQ(normalizeMessageType("sensor_msgs/msg/PointCloud2"), "sensor_msgs/PointCloud2");
  EXPECT_EQ(toSeconds(1577836980099104600LL), 1577836980.0991046);
}

// ---- poses ---------------------------------------------------------------------------------------------------

Eigen::Isometry3d pose(double x, double y, double z, double yaw) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  p.translation() << x, y, z;
  return p;
}

double yawOf(const Eigen::Isometry3d& p) { return std::atan2(p.linear()(1, 0), p.linear()(0, 0)); }

TEST(PoseTrack, InterpolatesBetweenNeighboursAndReachesOnlyAsFarAsAsked) {
  PoseTrack track;
  const std::int64_t s = 1000000000;
  track.add(2 * s, pose(2, 0, 0, M_PI / 2));  // out of order on purpose
  track.add(0, pose(0, 0, 0, 0));
  track.add(5 * s, pose(2, 9, 0, M_PI / 2));
  PoseLookupOptions params;
  params.max_gap = 2.5;
  params.tolerance = 0.1;
  Eigen::Isometry3d p;
  ASSERT_TRUE(track.lookup(s / 2, params, &p));
  EXPECT_NEAR(p.translation().x(), 0.5, 1e-12);
  EXPECT_NEAR(yawOf(p), M_PI / 8, 1e-12);
  ASSERT_TRUE(track.lookup(2 * s, params, &p));
  EXPECT_NEAR(yawOf(p), M_PI / 2, 1e-12);
  // 2 s .. 5 s is a 3 s gap: only the nearest pose within 0.1 s.
  EXPECT_FALSE(track.lookup(3 * s, params, &p));
  ASSERT_TRUE(track.lookup(5 * s - s / 20, params, &p));
  EXPECT_NEAR(p.translation().y(), 9.0, 1e-12);
  EXPECT_TRUE(track.lookup(-s / 20, params, &p));
  EXPECT_FALSE(track.lookup(-s / 5, params, &p));
  EXPECT_FALSE(track.lookup(6 * s, params, &p));
}

TEST(TransformBuffer, ChainsThroughTheCommonAncestor) {
  TransformBuffer tf;
  const auto add = [&](const char* parent, const char* child, std::int64_t t, const Eigen::Isometry3d& p, bool fixed) {
    TransformStamped m;
    m.frame_id = parent, m.child_frame_id = child, m.stamp_ns = t, m.transform = p;
    tf.add(m, fixed);
  };
  add("map", "odom", 0, pose(10, 0, 0, 0.3), true);
  add("odom", "base", 0, pose(0, 0, 0, 0), false);
  add("odom", "base", 1000000000, pose(4, 0, 0, 0), false);
  add("base", "lidar", 0, pose(0.5, 0, 1, M_PI), true);
  add("map", "gps", 0, pose(-3, 2, 0, -0.1), true);
  add("elsewhere", "base", 0, pose(99, 0, 0, 0), false);  // a second parent of base: ignored
  Eigen::Isometry3d p;
  ASSERT_TRUE(tf.lookup("map", "lidar", 500000000, PoseLookupOptions(), &p));
  const Eigen::Isometry3d expected = pose(10, 0, 0, 0.3) * pose(2, 0, 0, 0) * pose(0.5, 0, 1, M_PI);
  EXPECT_LT((p.matrix() - expected.matrix()).norm(), 1e-12);
  ASSERT_TRUE(tf.lookup("gps", "lidar", 500000000, PoseLookupOptions(), &p));
  EXPECT_LT((p.matrix() - (pose(-3, 2, 0, -0.1).inverse() * expected).matrix()).norm(), 1e-12);
  EXPECT_FALSE(tf.lookup("map", "lidar", 3000000000, PoseLookupOptions(), &p));  // beyond the dynamic edge
  EXPECT_TRUE(tf.connected("gps", "lidar"));
  EXPECT_FALSE(tf.connected("map", "camera"));
  EXPECT_FALSE(tf.connected("map", "elsewhere"));
}

// ---- recordings, end to end ------------------------------------------------------------------------------------

const std::string kTool = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_dataset";
const std::string kLivox = "data/hku_livox_loop1";
constexpr int kScans = 30;

struct ToolRun {
  int status = -1;
  std::string out;
};

ToolRun run(const std::string& cmd) {
  ToolRun r;
  r.out = pcl_hfl_test::runCommand(cmd + " 2>&1", &r.status);
  return r;
}

std::string q(const std::string& s) { return "'" + s + "'"; }

// Writes a bag with test/make_bags.py; ROS 1 bags need the python that has python3-rosbag (found by CMake).
// The source poses as the sequence reader gives them (nearest rotations), at 17 digits: the bag's quaternions are those
// of exact rotations.
bool makeBag(const std::string& format, const std::string& out, const std::string& extra = "") {
  const std::string python = format == "ros1" ? PCL_HFL_ROS_PYTHON : "python3";
  if (python.empty()) return false;
  const std::string src = pcl_hfl_test::sharedDir() + "/" + kLivox;
  std::ostringstream poses;
  poses.precision(17);
  for (const auto& p : datasets::readKittiPoses(src + "/optimized_poses.txt"))
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) poses << p.matrix()(r, c) << (r == 2 && c == 3 ? "\n" : " ");
  const std::string pose_file = out + ".poses.txt";
  io::writeFileAtomically(pose_file, poses.str());
  const ToolRun r = run(python + " " + q(std::string(PCL_HFL_SOURCE_DIR) + "/test/make_bags.py") + " " + format + " " +
                        q(out) + " --sequence " + q(src) + " --poses " + q(pose_file) + " --count " +
                        std::to_string(kScans) + " " + extra);
  EXPECT_EQ(r.status, 0) << r.out;
  return r.status == 0;
}

#define REQUIRE_ROS1_WRITER()                                                                                  \
  do {                                                                                                         \
    if (std::string(PCL_HFL_ROS_PYTHON).empty())                                                               \
      GTEST_SKIP() << "no python3 with python3-rosbag (scripts/install_deps.sh installs it): no ROS 1 bag to read"; \
    if (!canReadRos1Bags()) GTEST_SKIP() << "built without rosbag_storage (PCL_HFL_WITH_ROSBAG=OFF)";         \
  } while (0)

std::vector<double> readNumbers(const std::string& path) {
  std::vector<double> v;
  std::ifstream in(path);
  for (double x; in >> x;) v.push_back(x);
  return v;
}

pcl::PointCloud<pcl::PointXYZI> loadXyzi(const std::string& path) {
  pcl::PointCloud<pcl::PointXYZI> c;
  EXPECT_EQ(pcl::io::loadPCDFile(path, c), 0) << path;
  return c;
}

/** The imported sequence in \p dir holds exactly source frames \p indices: the same points and intensities, poses to
 *  1e-9, times to the microsecond. */
void expectSourceFrames(const std::string& dir, const std::vector<int>& indices) {
  const std::string src = pcl_hfl_test::sharedDir() + "/" + kLivox;
  const auto source_poses = datasets::readKittiPoses(src + "/optimized_poses.txt");
  const auto source_times = readNumbers(src + "/times.txt");
  const datasets::Sequence seq = datasets::readSequence(dir, datasets::SequenceLayout::kSequence);
  ASSERT_EQ(seq.size(), indices.size());
  for (std::size_t k = 0; k < indices.size(); ++k) {
    const int i = indices[k];
    char name[32];
    std::snprintf(name, sizeof name, "/scans/%06d.pcd", i);
    const auto expected = loadXyzi(src + name), got = loadXyzi(seq.frames[k].file);
    ASSERT_EQ(got.size(), expected.size()) << k;
    std::size_t differing = 0;
    for (std::size_t p = 0; p < got.size(); ++p)
      differing += got[p].x != expected[p].x || got[p].y != expected[p].y || got[p].z != expected[p].z ||
                   got[p].intensity != expected[p].intensity;
    EXPECT_EQ(differing, 0u) << "frame " << i;
    EXPECT_LT((seq.frames[k].pose.matrix() - source_poses[static_cast<std::size_t>(i)].matrix()).cwiseAbs().maxCoeff(), 1e-9)
        << "frame " << i;
    EXPECT_NEAR(seq.frames[k].time, source_times[static_cast<std::size_t>(i)], 1e-6) << "frame " << i;
  }
}

std::vector<int> range(int from, int to, int step = 1) {
  std::vector<int> v;
  for (int i = from; i < to; i += step) v.push_back(i);
  return v;
}

class BagImport : public ::testing::Test {
 protected:
  void SetUp() override { PCL_HFL_REQUIRE_SHARED(kLivox); }
  ToolRun import(const std::string& bag, const std::string& args, const std::string& out_name = "seq") {
    const std::string topic = args.find("--cloud-topic") == std::string::npos ? " --cloud-topic /points" : "";
    return run(kTool + " import rosbag " + q(bag) + topic + " -q --convert " + q(tmp_ / out_name) + " " + args);
  }
  /** The tool failed with status \p status and one line holding \p fragment. */
  void expectError(const ToolRun& r, int status, const std::string& fragment) {
    EXPECT_EQ(r.status, status) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    EXPECT_NE(r.out.find(fragment), std::string::npos) << r.out;
  }
  TempDir tmp_;
};

TEST_F(BagImport, Ros1OdometryBagGivesTheSourceSequence) {
  REQUIRE_ROS1_WRITER();
  ASSERT_TRUE(makeBag("ros1", tmp_ / "a.bag", "--compression lz4"));
  const ToolRun r = import(tmp_ / "a.bag", "--odom-topic /odom --manifest " + q(tmp_ / "m.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("30 clouds written"), std::string::npos) << r.out;
  expectSourceFrames(tmp_ / "seq", range(0, kScans));
  EXPECT_TRUE(fs::exists(tmp_ / "m.csv"));
}

TEST_F(BagImport, Ros1TfBagChainsMapBaseLidar) {
  REQUIRE_ROS1_WRITER();
  ASSERT_TRUE(makeBag("ros1", tmp_ / "tf.bag", "--pose-source tf --compression bz2"));
  const ToolRun r = import(tmp_ / "tf.bag", "--tf-frames map");
  ASSERT_EQ(r.status, 0) << r.out;
  expectSourceFrames(tmp_ / "seq", range(0, kScans));
  const ToolRun named = import(tmp_ / "tf.bag", "--tf-frames map,lidar --every 3", "every3");
  ASSERT_EQ(named.status, 0) << named.out;
  expectSourceFrames(tmp_ / "every3", range(0, kScans, 3));
}

TEST_F(BagImport, Ros2BagsLittleAndBigEndianGiveTheSourceSequence) {
  ASSERT_TRUE(makeBag("ros2", tmp_ / "r2"));
  const ToolRun folder = import(tmp_ / "r2", "--odom-topic /odom");
  ASSERT_EQ(folder.status, 0) << folder.out;
  expectSourceFrames(tmp_ / "seq", range(0, kScans));
  ASSERT_TRUE(makeBag("ros2", tmp_ / "be", "--big-endian --pose-source tf"));
  const ToolRun file = import(tmp_ / "be/be_0.db3", "--tf-frames map,lidar", "be_seq");
  ASSERT_EQ(file.status, 0) << file.out;
  expectSourceFrames(tmp_ / "be_seq", range(0, kScans));
}

// The values of one float32 / uint8 field of every point of a PCD (the fields our writer writes).
template <typename T>
std::vector<T> pcdField(const std::string& path, const std::string& name) {
  pcl::PCLPointCloud2 cloud;
  EXPECT_EQ(pcl::io::loadPCDFile(path, cloud), 0) << path;
  const auto f = std::find_if(cloud.fields.begin(), cloud.fields.end(), [&](const pcl::PCLPointField& x) { return x.name == name; });
  if (f == cloud.fields.end()) {
    ADD_FAILURE() << path << " has no field " << name;
    return {};
  }
  std::vector<T> v(cloud.width * cloud.height);
  for (std::size_t i = 0; i < v.size(); ++i) std::memcpy(&v[i], &cloud.data[i * cloud.point_step + f->offset], sizeof(T));
  return v;
}

TEST_F(BagImport, OrganisedBigEndianOusterCloudsKeepPointsTimesAndRings) {
  const std::string src = pcl_hfl_test::sharedDir() + "/" + kLivox;
  for (const std::string format : {"ros1", "ros2"}) {
    if (format == "ros1" && (std::string(PCL_HFL_ROS_PYTHON).empty() || !canReadRos1Bags())) continue;
    const std::string bag = tmp_ / ("ouster_" + format + (format == "ros1" ? ".bag" : ""));
    ASSERT_TRUE(makeBag(format, bag, "--ouster"));
    const ToolRun r = import(bag, "--odom-topic /odom --every 7", format);
    ASSERT_EQ(r.status, 0) << r.out;
    const datasets::Sequence seq = datasets::readSequence(tmp_ / format, datasets::SequenceLayout::kSequence);
    ASSERT_EQ(seq.size(), 5u) << format;
    for (std::size_t k = 0; k < seq.size(); ++k) {
      char name[32];
      std::snprintf(name, sizeof name, "/scans/%06zu.pcd", 7 * k);
      const auto expected = loadXyzi(src + name), got = loadXyzi(seq.frames[k].file);
      ASSERT_EQ(got.size(), expected.size()) << format << " " << k << ": the NaN row dropped, every point kept";
      const auto t = pcdField<float>(seq.frames[k].file, "t");
      const auto label = pcdField<std::uint8_t>(seq.frames[k].file, "label");
      ASSERT_EQ(t.size(), got.size());
      ASSERT_EQ(label.size(), got.size());
      std::size_t differing = 0;
      for (std::size_t p = 0; p < got.size(); ++p)
        differing += got[p].x != expected[p].x || got[p].y != expected[p].y || got[p].z != expected[p].z ||
                     got[p].intensity != std::floor(expected[p].intensity) ||
                     t[p] != static_cast<float>(static_cast<double>(p) * 1e-6) || label[p] != p % 64;
      EXPECT_EQ(differing, 0u) << format << " frame " << 7 * k;
    }
  }
}

TEST_F(BagImport, TimeRangeAndMinMotionSelectTheExpectedClouds) {
  ASSERT_TRUE(makeBag("ros2", tmp_ / "r2"));
  const auto times = readNumbers(pcl_hfl_test::sharedDir() + "/" + kLivox + "/times.txt");
  // The bag starts with the first cloud's stamp (its /tf_static and /odom); stamps halfway between clouds.
  char window[128];
  std::snprintf(window, sizeof window, "--start %.6f --end %.6f", (times[9] + times[10]) / 2 - times[0],
                (times[19] + times[20]) / 2 - times[0]);
  const ToolRun r = import(tmp_ / "r2", std::string("--odom-topic /odom ") + window);
  ASSERT_EQ(r.status, 0) << r.out;
  expectSourceFrames(tmp_ / "seq", range(10, 20));
  // --min-motion: greedy on the source positions.
  const auto poses = datasets::readKittiPoses(pcl_hfl_test::sharedDir() + "/" + kLivox + "/optimized_poses.txt");
  std::vector<int> kept{0};
  for (int i = 1; i < kScans; ++i)
    if ((poses[static_cast<std::size_t>(i)].translation() - poses[static_cast<std::size_t>(kept.back())].translation()).norm() >= 1.5)
      kept.push_back(i);
  ASSERT_GT(kept.size(), 3u);
  ASSERT_LT(kept.size(), static_cast<std::size_t>(kScans));
  const ToolRun m = import(tmp_ / "r2", "--odom-topic /odom --min-motion 1.5", "moved");
  ASSERT_EQ(m.status, 0) << m.out;
  expectSourceFrames(tmp_ / "moved", kept);
}

TEST_F(BagImport, LibraryReportCountsWhatItSkipped) {
  ASSERT_TRUE(makeBag("ros2", tmp_ / "r2", "--odom-count 20"));
  BagImportOptions p;
  p.cloud_topic = "/points";
  p.odometry_topic = "/odom";
  p.lookup.tolerance = 0.0;
  p.every = 2;
  const BagImportReport report = importBag(tmp_ / "r2", tmp_ / "lib", p);
  EXPECT_EQ(report.clouds_on_topic, 30u);
  EXPECT_EQ(report.clouds_in_range, 30u);
  EXPECT_EQ(report.skipped_every, 15u);
  EXPECT_EQ(report.skipped_no_pose, 5u);  // 20, 22, ..., 28
  EXPECT_EQ(report.written, 10u);
  expectSourceFrames(tmp_ / "lib", range(0, 20, 2));
}

TEST_F(BagImport, BadRecordingsFailWithOneLine) {
  REQUIRE_ROS1_WRITER();
  ASSERT_TRUE(makeBag("ros1", tmp_ / "a.bag", "--odom-count 10"));
  const ToolRun topics = run(kTool + " import rosbag " + q(tmp_ / "a.bag") + " --list-topics");
  ASSERT_EQ(topics.status, 0) << topics.out;
  EXPECT_NE(topics.out.find("/points\tsensor_msgs/PointCloud2\t30"), std::string::npos) << topics.out;
  expectError(import(tmp_ / "a.bag", "--odom-topic /odom --cloud-topic /velodyne_points"), 1,
              "has no topic /velodyne_points; its topics: /odom (nav_msgs/Odometry, 10), /points "
              "(sensor_msgs/PointCloud2, 30), /tf_static (tf2_msgs/TFMessage, 1)");
  expectError(import(tmp_ / "a.bag", "--odom-topic /odom --cloud-topic /odom"), 1,
              "topic /odom of '" + tmp_ / "a.bag" + "' carries nav_msgs/Odometry, not sensor_msgs/PointCloud2");
  expectError(import(tmp_ / "a.bag", "--odom-topic /points"), 1, "carries sensor_msgs/PointCloud2, not nav_msgs/Odometry");
  // Odometry covers the first 10 clouds only.
  expectError(import(tmp_ / "a.bag", "--odom-topic /odom --start 11 --pose-tolerance 0"), 1,
              "no pose for the clouds of /points in [11.000, end] s after the bag's start (clouds at ");
  expectError(import(tmp_ / "a.bag", "--tf-frames map"), 1, "has no topic /tf");
  expectError(import(tmp_ / "a.bag", "--tf-frames map --tf-topic /tf_static"), 1,
              "do not connect 'map' and 'lidar' (frames: base_link lidar)");
  expectError(import(tmp_ / "a.bag", ""), 2, "give one pose source");

  // Truncated: the index at the end is gone.
  const std::string bytes = io::readFile(tmp_ / "a.bag");
  io::writeFileAtomically(tmp_ / "cut.bag", bytes.substr(0, bytes.size() * 2 / 3));
  expectError(import(tmp_ / "cut.bag", "--odom-topic /odom"), 1,
              "'" + tmp_ / "cut.bag" + "' is not a readable ROS 1 bag (rosbag_storage: ");
  expectError(import(tmp_ / "cut.bag", "--odom-topic /odom"), 1, "); a truncated recording needs `rosbag reindex`");
  // A cloud whose data is a point short.
  ASSERT_TRUE(makeBag("ros1", tmp_ / "short.bag", "--short-data 4"));
  expectError(import(tmp_ / "short.bag", "--odom-topic /odom"), 1, "sensor_msgs/PointCloud2: data holds ");
  // A corrupted compressed chunk.
  ASSERT_TRUE(makeBag("ros1", tmp_ / "bz2.bag", "--compression bz2"));
  std::string bz2 = io::readFile(tmp_ / "bz2.bag");
  for (std::size_t i = bz2.size() / 2; i < bz2.size() / 2 + 64; ++i) bz2[i] = static_cast<char>(bz2[i] ^ 0x5a);
  io::writeFileAtomically(tmp_ / "bad_chunk.bag", bz2);
  expectError(import(tmp_ / "bad_chunk.bag", "--odom-topic /odom"), 1,
              "'" + tmp_ / "bad_chunk.bag" + "' holds a corrupt chunk or record (rosbag_storage: ");
}

TEST_F(BagImport, BadRos2RecordingsFailWithOneLine) {
  ASSERT_TRUE(makeBag("ros2", tmp_ / "r2", "--short-data 2"));
  expectError(import(tmp_ / "r2", "--odom-topic /odom"), 1,
              "sensor_msgs/PointCloud2: data holds 69408 bytes, width 4339 x height 1 x point_step 16 needs 69424");
  expectError(import(tmp_ / "r2", "--odom-topic /odom --cloud-topic /scan"), 1,
              "has no topic /scan; its topics: /odom (nav_msgs/Odometry, 30), /points (sensor_msgs/PointCloud2, 30), "
              "/tf (tf2_msgs/TFMessage, 0), /tf_static (tf2_msgs/TFMessage, 1)");
  io::writeFileAtomically(tmp_ / "x.mcap", "\x89MCAP0\r\n");
  expectError(import(tmp_ / "x.mcap", "--identity-poses"), 1, "convert it with `ros2 bag convert`");
  io::writeFileAtomically(tmp_ / "junk.db3", std::string(4096, 'j'));
  expectError(import(tmp_ / "junk.db3", "--identity-poses"), 1, "is not a readable ROS 2 bag (sqlite: ");
  // Truncated: half of the database file.
  const std::string db = io::readFile(tmp_ / "r2/r2_0.db3");
  io::writeFileAtomically(tmp_ / "half.db3", db.substr(0, db.size() / 2));
  const ToolRun half = import(tmp_ / "half.db3", "--identity-poses");
  EXPECT_EQ(half.status, 1) << half.out;
  EXPECT_EQ(std::count(half.out.begin(), half.out.end(), '\n'), 1) << half.out;
}

TEST_F(BagImport, IdentityPosesOnlyWhenAskedFor) {
  ASSERT_TRUE(makeBag("ros2", tmp_ / "r2"));
  const ToolRun r = import(tmp_ / "r2", "--identity-poses --every 10");
  ASSERT_EQ(r.status, 0) << r.out;
  const auto seq = datasets::readSequence(tmp_ / "seq", datasets::SequenceLayout::kSequence);
  ASSERT_EQ(seq.size(), 3u);
  for (const auto& f : seq.frames) EXPECT_TRUE(f.pose.isApprox(Eigen::Isometry3d::Identity(), 1e-15));
}

}  // namespace
