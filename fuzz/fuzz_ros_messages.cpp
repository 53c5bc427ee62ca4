// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: the ROS message decoders (ROS 1 serialisation and CDR, either byte order) and the PointCloud2
// decoder behind them, on any bytes. The first byte picks the serialisation (bit 0) and the message type (the rest);
// the decoders keep their contracts: finite points, every point of the message counted once, fields beside points.
#include <pcl_hfl/bags/point_cloud2.h>
#include <pcl_hfl/bags/ros_messages.h>

#include "fuzz_support.h"

using namespace pcl_hfl::bags;

namespace {

void checkRotation(const Eigen::Isometry3d& p) {
  if (!p.matrix().allFinite() || !(p.linear() * p.linear().transpose()).isIdentity(1e-9)) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const Serialization s = (data[0] & 1) ? Serialization::kCdr : Serialization::kRos1;
  const int type = (data[0] >> 1) % 3;
  ++data, --size;
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    if (type == 0) {
      const PointCloud2 m = decodePointCloud2Message(data, size, s);
      const DecodedCloud c = decodePointCloud2(m);
      const auto n = static_cast<std::size_t>(c.points.rows());
      if (!c.points.allFinite() || n + c.num_non_finite != c.num_in_message) std::abort();
      if ((!c.intensity.empty() && c.intensity.size() != n) || (!c.time.empty() && c.time.size() != n) ||
          (!c.ring.empty() && c.ring.size() != n))
        std::abort();
    } else if (type == 1) {
      checkRotation(decodeOdometry(data, size, s).pose);
    } else {
      for (const auto& t : decodeTfMessage(data, size, s)) checkRotation(t.transform);
    }
  });
  return 0;
}
