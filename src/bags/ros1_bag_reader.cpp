// SPDX-License-Identifier: BSD-3-Clause
// ROS 1 bags through Debian's rosbag_storage (no ROS master, no message packages: the bytes of each message are
// handed to our decoders). Built only with PCL_HFL_WITH_ROSBAG; without it openRos1Bag says how to get it.
#include <pcl_hfl/bags/bag_reader.h>

#include <map>
#include <new>

#include <pcl_hfl/exceptions.h>

#ifdef PCL_HFL_WITH_ROSBAG
#include <console_bridge/console.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include "io/reader_guard.h"
#endif

namespace pcl_hfl {
namespace bags {

#ifdef PCL_HFL_WITH_ROSBAG
namespace {

ros::Time rosTime(std::int64_t ns) {
  if (ns <= 0) return ros::TIME_MIN;
  if (static_cast<std::uint64_t>(ns) >= ros::TIME_MAX.toNSec()) return ros::TIME_MAX;
  ros::Time t;
  t.fromNSec(static_cast<std::uint64_t>(ns));
  return t;
}

class Ros1Bag : public BagReader {
 public:
  explicit Ros1Bag(const std::string& path) : BagReader(path) {
    // rosbag_storage logs through console_bridge; its errors reach the user as our exceptions instead.
    console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);
    guard("is not a readable ROS 1 bag", "; a truncated recording needs `rosbag reindex`", [&] {
      bag_.open(path, rosbag::bagmode::Read);
      rosbag::View all(bag_);
      std::map<std::string, TopicInfo> topics;
      for (const rosbag::ConnectionInfo* c : all.getConnections()) {
        TopicInfo& t = topics[c->topic];
        t.name = c->topic;
        t.type = normalizeMessageType(c->datatype);
      }
      for (auto& [name, t] : topics) {
        t.messages = rosbag::View(bag_, rosbag::TopicQuery(name)).size();
        topics_.push_back(t);
      }
      if (all.size() > 0) {
        first_ = static_cast<std::int64_t>(all.getBeginTime().toNSec());
        last_ = static_cast<std::int64_t>(all.getEndTime().toNSec());
      }
    });
  }

  std::vector<TopicInfo> getTopics() const override { return topics_; }
  void getTimeRange(std::int64_t* first, std::int64_t* last) const override {
    *first = first_;
    *last = last_;
  }

  void readMessages(const std::vector<std::string>& topics, const Visitor& visit, std::int64_t begin_ns,
                    std::int64_t end_ns) override {
    guard("holds a corrupt chunk or record", "", [&] {
      rosbag::View view(bag_, rosbag::TopicQuery(topics), rosTime(begin_ns), rosTime(end_ns));
      std::vector<std::uint8_t> buffer;
      std::string topic, type;
      for (const rosbag::MessageInstance& m : view) {
        buffer.resize(m.size());
        ros::serialization::OStream stream(buffer.data(), static_cast<std::uint32_t>(buffer.size()));
        m.write(stream);
        topic = m.getTopic();
        type = normalizeMessageType(m.getDataType());
        BagMessage msg;
        msg.topic = &topic;
        msg.type = &type;
        msg.time_ns = static_cast<std::int64_t>(m.getTime().toNSec());
        msg.data = buffer.data();
        msg.size = buffer.size();
        msg.serialization = Serialization::kRos1;
        visit(msg);
      }
    });
  }

 private:
  // Only our typed errors leave: rosbag_storage's (BagException, boost's, the standard library's) become a
  // FormatError saying \p what is wrong, with rosbag_storage's words, and \p hint.
  template <typename F>
  void guard(const char* what, const char* hint, F&& f) {
    try {
      f();
    } catch (const Exception&) {
      throw;
    } catch (const std::bad_alloc&) {
      throw FormatError("'" + getPath() + "' " + what + " (a record claims more than memory holds)" + hint);
    } catch (const std::exception& e) {
      throw FormatError("'" + getPath() + "' " + what + " (rosbag_storage: " + io::clipped(e.what(), 100) + ")" + hint);
    }
  }

  rosbag::Bag bag_;
  std::vector<TopicInfo> topics_;
  std::int64_t first_ = 0, last_ = 0;
};

}  // namespace

bool canReadRos1Bags() { return true; }

BagReader::Ptr openRos1Bag(const std::string& path) { return std::make_unique<Ros1Bag>(path); }

#else

bool canReadRos1Bags() { return false; }

BagReader::Ptr openRos1Bag(const std::string& path) {
  throw InvalidInputError("'" + path + "' is a ROS 1 bag, and this pcl_hfl was built without rosbag_storage: "
                          "install librosbag-storage-dev and rebuild (PCL_HFL_WITH_ROSBAG)");
}

#endif

}  // namespace bags
}  // namespace pcl_hfl
