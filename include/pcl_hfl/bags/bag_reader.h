// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file bag_reader.h Messages of a ROS recording, whatever its container: a ROS 1 `.bag` (read through Debian's
 *  rosbag_storage, where the library was built with it) or a ROS 2 bag (`.db3` SQLite files, or the folder holding
 *  them and metadata.yaml). `.mcap` is not read (docs/rosbags.md: `ros2 bag convert` to sqlite3 first). */
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/bags/ros_messages.h>

namespace pcl_hfl {
namespace bags {

struct TopicInfo {
  std::string name;
  std::string type;  ///< normalized (ros_messages.h: "sensor_msgs/PointCloud2" for ROS 1 and ROS 2)
  std::uint64_t messages = 0;
};

/** One message: its bytes are valid during the visit only. */
struct BagMessage {
  const std::string* topic = nullptr;
  const std::string* type = nullptr;  ///< normalized
  std::int64_t time_ns = 0;           ///< when the recorder received it (not the header stamp)
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
  Serialization serialization = Serialization::kRos1;
};

/** A recording opened for reading. */
class BagReader {
 public:
  using Ptr = std::unique_ptr<BagReader>;
  using Visitor = std::function<void(const BagMessage&)>;
  static constexpr std::int64_t kBeginning = std::numeric_limits<std::int64_t>::min();
  static constexpr std::int64_t kEnd = std::numeric_limits<std::int64_t>::max();

  virtual ~BagReader() = default;
  /** Every topic, by name. */
  virtual std::vector<TopicInfo> getTopics() const = 0;
  /** The record times of the first and last message (0, 0 for an empty bag). */
  virtual void getTimeRange(std::int64_t* first_ns, std::int64_t* last_ns) const = 0;
  /** Visits the messages of \p topics received in [begin_ns, end_ns], in record-time order. \throws FormatError
   *  (a corrupt or truncated recording), IOError. */
  virtual void readMessages(const std::vector<std::string>& topics, const Visitor& visit,
                            std::int64_t begin_ns = kBeginning, std::int64_t end_ns = kEnd) = 0;
  const std::string& getPath() const { return path_; }

  /** "'/a' (sensor_msgs/PointCloud2, 10 messages), ..." for messages that name the topics a bag has. */
  std::string describeTopics() const;
  /** The topic named \p name, which must carry \p type. \throws InvalidInputError naming the topics the bag has, or
   *  the topic's type. */
  TopicInfo requireTopic(const std::string& name, const std::string& type) const;

 protected:
  explicit BagReader(std::string path) : path_(std::move(path)) {}

 private:
  std::string path_;
};

/** Whether ROS 1 bags can be read (the library was built with rosbag_storage: PCL_HFL_WITH_ROSBAG). */
bool canReadRos1Bags();

/** Opens \p path by its form: `*.bag` ROS 1; `*.db3` or a folder of them (ROS 2). \throws IOError (cannot open),
 *  FormatError (not a bag, truncated, `.mcap`), InvalidInputError (a ROS 1 bag in a build without rosbag_storage). */
BagReader::Ptr openBag(const std::string& path);

/** The container readers behind openBag. */
BagReader::Ptr openRos1Bag(const std::string& path);
BagReader::Ptr openRos2Bag(const std::string& path);

}  // namespace bags
}  // namespace pcl_hfl
