// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file ros_messages.h The ROS messages a recording's import reads (sensor_msgs/PointCloud2, nav_msgs/Odometry,
 *  tf2_msgs/TFMessage), decoded from either serialisation: ROS 1's (little-endian, packed, as in a .bag) and ROS 2's
 *  CDR (a 4-byte encapsulation header naming the byte order, each value aligned to its size, as in a .db3). One
 *  decoder of each message for both, so the two bag formats cannot drift apart. */
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace pcl_hfl {
namespace bags {

/** How a message's bytes are encoded. */
enum class Serialization {
  kRos1,  ///< ROS 1: little-endian, no padding, strings as uint32 length + bytes, header with a seq number
  kCdr,   ///< ROS 2: CDR / XCDR2 plain (encapsulation 0x0000-0x0001, 0x0006-0x0007), strings NUL-terminated
};

/** Nanoseconds since the epoch -> seconds, exact to the double nearest to sec + nsec * 1e-9. */
double toSeconds(std::int64_t nanoseconds);

/** The message type without ROS 2's "/msg/" ("sensor_msgs/msg/PointCloud2" -> "sensor_msgs/PointCloud2"). */
std::string normalizeMessageType(const std::string& type);

constexpr const char* kPointCloud2Type = "sensor_msgs/PointCloud2";
constexpr const char* kOdometryType = "nav_msgs/Odometry";
constexpr const char* kTfMessageType = "tf2_msgs/TFMessage";

/** sensor_msgs/PointField; datatype: 1 INT8, 2 UINT8, 3 INT16, 4 UINT16, 5 INT32, 6 UINT32, 7 FLOAT32, 8 FLOAT64. */
struct PointField {
  std::string name;
  std::uint32_t offset = 0;
  std::uint8_t datatype = 0;
  std::uint32_t count = 1;
};

/** sensor_msgs/PointCloud2 as it is in the message (bytes not yet decoded: point_cloud2.h does that). */
struct PointCloud2 {
  std::int64_t stamp_ns = 0;  ///< header.stamp
  std::string frame_id;
  std::uint32_t height = 0, width = 0;
  std::vector<PointField> fields;
  bool is_bigendian = false;
  std::uint32_t point_step = 0, row_step = 0;
  std::vector<std::uint8_t> data;
  bool is_dense = false;
};

/** nav_msgs/Odometry: the pose of child_frame_id in frame_id (twist and covariances are not kept). */
struct Odometry {
  std::int64_t stamp_ns = 0;
  std::string frame_id, child_frame_id;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  ///< frame_T_child
};

/** geometry_msgs/TransformStamped: child_frame_id's coordinates -> frame_id's. */
struct TransformStamped {
  std::int64_t stamp_ns = 0;
  std::string frame_id, child_frame_id;
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();  ///< frame_T_child
};

/** Decoders of a whole message. Quaternions are normalized (a zero or non-finite one is refused), trailing bytes are
 *  allowed (newer message versions append fields). \throws FormatError naming the message type and what is wrong
 *  (truncated, a length beyond the message, an unknown CDR encapsulation). */
PointCloud2 decodePointCloud2Message(const std::uint8_t* data, std::size_t size, Serialization serialization);
Odometry decodeOdometry(const std::uint8_t* data, std::size_t size, Serialization serialization);
std::vector<TransformStamped> decodeTfMessage(const std::uint8_t* data, std::size_t size, Serialization serialization);

}  // namespace bags
}  // namespace pcl_hfl
