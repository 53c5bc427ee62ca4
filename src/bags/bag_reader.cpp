// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/bags/bag_reader.h>

#include <filesystem>

#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace bags {

namespace fs = std::filesystem;

std::string BagReader::describeTopics() const {
  std::string s;
  for (const auto& t : getTopics()) {
    if (s.size() > 400) return s + ", ...";
    s += (s.empty() ? "" : ", ") + io::clipped(t.name, 60) + " (" + io::clipped(t.type, 60) + ", " +
         std::to_string(t.messages) + ")";
  }
  return s.empty() ? "none" : s;
}

TopicInfo BagReader::requireTopic(const std::string& name, const std::string& type) const {
  for (const auto& t : getTopics()) {
    if (t.name != name) continue;
    if (t.type != type)
      throw InvalidInputError("topic " + io::clipped(name, 60) + " of '" + path_ + "' carries " +
                              io::clipped(t.type, 60) + ", not " + type);
    return t;
  }
  throw InvalidInputError("'" + path_ + "' has no topic " + io::clipped(name, 60) + "; its topics: " + describeTopics());
}

BagReader::Ptr openBag(const std::string& path) {
  const fs::path p(path);
  std::error_code ec;
  if (!fs::exists(p, ec)) throw IOError("cannot open '" + path + "': no such file or folder");
  const std::string ext = p.extension().string();
  if (ext == ".mcap")
    throw FormatError("'" + path + "' is MCAP, which is not read: convert it with `ros2 bag convert` to the sqlite3 "
                      "storage (docs/rosbags.md)");
  if (ext == ".bag") return openRos1Bag(path);
  if (ext == ".db3" || fs::is_directory(p, ec)) return openRos2Bag(path);
  throw FormatError("'" + path + "' is neither a ROS 1 .bag nor a ROS 2 bag (.db3 or its folder)");
}

}  // namespace bags
}  // namespace pcl_hfl
