// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: a ROS 2 bag (.db3, SQLite) on any bytes: opened, its topics listed, every message visited and
// decoded by its topic's type. Only typed errors leave the reader and the decoders.
#include <pcl_hfl/bags/bag_reader.h>
#include <pcl_hfl/bags/point_cloud2.h>

#include "fuzz_support.h"

using namespace pcl_hfl::bags;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".db3");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const BagReader::Ptr bag = openRos2Bag(path);
    std::vector<std::string> topics;
    for (const auto& t : bag->getTopics()) topics.push_back(t.name);
    bag->readMessages(topics, [](const BagMessage& m) {
      pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
        if (*m.type == kPointCloud2Type) decodePointCloud2(decodePointCloud2Message(m.data, m.size, m.serialization));
        if (*m.type == kOdometryType) decodeOdometry(m.data, m.size, m.serialization);
        if (*m.type == kTfMessageType) decodeTfMessage(m.data, m.size, m.serialization);
      });
    });
  });
  return 0;
}
