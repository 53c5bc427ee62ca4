// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/bags/ros_messages.h>

#include <cmath>
#include <cstring>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace bags {
namespace {

// Reads the fields of one message in order. ROS 1: packed little-endian. CDR: after the 4-byte encapsulation header
// (byte 1: 0/1 = CDR big/little endian, 6/7 = XCDR2 plain big/little endian), each primitive is aligned to its size
// (XCDR2: at most 4) counted from the end of that header.
class FieldReader {
 public:
  FieldReader(const std::uint8_t* data, std::size_t size, Serialization s, const char* type)
      : data_(data), size_(size), cdr_(s == Serialization::kCdr), type_(type) {
    if (!cdr_) return;
    if (size < 4) fail("has no CDR encapsulation header");
    if (data[0] != 0 || (data[1] != 0 && data[1] != 1 && data[1] != 6 && data[1] != 7))
      fail("has CDR encapsulation " + std::to_string(data[0]) + "," + std::to_string(data[1]) +
           " (plain CDR / XCDR2 only)");
    big_ = data[1] == 0 || data[1] == 6;
    max_align_ = data[1] >= 6 ? 4 : 8;
    pos_ = origin_ = 4;
  }

  [[noreturn]] void fail(const std::string& what) const { throw FormatError(std::string(type_) + " message " + what); }

  void align(std::size_t n) {
    if (!cdr_) return;
    n = n < max_align_ ? n : max_align_;
    const std::size_t rel = pos_ - origin_;
    need((n - rel % n) % n);
    pos_ += (n - rel % n) % n;
  }
  void need(std::size_t n) const {
    if (n > size_ - pos_) fail("is truncated (" + std::to_string(size_) + " bytes)");
  }

  template <typename T>
  T read() {
    align(sizeof(T));
    need(sizeof(T));
    unsigned char b[sizeof(T)];
    std::memcpy(b, data_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    if (big_)
      for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }

  /** A sequence's element count, checked against the bytes left (each element takes at least \p min_bytes). */
  std::uint32_t length(std::size_t min_bytes, const char* what) {
    const std::uint32_t n = read<std::uint32_t>();
    if (static_cast<std::uint64_t>(n) * min_bytes > size_ - pos_)
      fail("claims " + std::to_string(n) + " " + what + " beyond its " + std::to_string(size_) + " bytes");
    return n;
  }

  std::string string() {
    const std::uint32_t n = length(1, "string bytes");
    std::string s(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    if (cdr_) {  // the length counts the terminating NUL
      if (n == 0 || s.back() != '\0') fail("has a string without its NUL terminator");
      s.pop_back();
    }
    return s;
  }

  std::vector<std::uint8_t> bytes() {
    const std::uint32_t n = length(1, "data bytes");
    std::vector<std::uint8_t> v(data_ + pos_, data_ + pos_ + n);
    pos_ += n;
    return v;
  }

  std::int64_t headerStamp(std::string* frame_id) {
    if (!cdr_) read<std::uint32_t>();  // ROS 1 header.seq
    const std::int64_t sec = cdr_ ? std::int64_t(read<std::int32_t>()) : std::int64_t(read<std::uint32_t>());
    const std::uint32_t nsec = read<std::uint32_t>();
    *frame_id = string();
    return sec * 1000000000 + nsec;
  }

  Eigen::Isometry3d pose() {  // Point/Vector3 then Quaternion: 7 float64
    double v[7];
    for (double& x : v) x = read<double>();
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    const double norm = q.norm();
    for (double x : v)
      if (!std::isfinite(x)) fail("holds a non-finite pose");
    if (!(norm > 1e-6)) fail("holds a zero quaternion");
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.linear() = q.normalized().toRotationMatrix();
    p.translation() << v[0], v[1], v[2];
    return p;
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_, pos_ = 0, origin_ = 0, max_align_ = 8;
  bool cdr_, big_ = false;
  const char* type_;
};

}  // namespace

double toSeconds(std::int64_t ns) {
  const std::int64_t sec = ns / 1000000000, rem = ns % 1000000000;
  return static_cast<double>(sec) + static_cast<double>(rem) * 1e-9;
}

std::string normalizeMessageType(const std::string& type) {
  const auto at = type.find("/msg/");
  return at == std::string::npos ? type : type.substr(0, at) + "/" + type.substr(at + 5);
}

PointCloud2 decodePointCloud2Message(const std::uint8_t* data, std::size_t size, Serialization s) {
  FieldReader r(data, size, s, kPointCloud2Type);
  PointCloud2 m;
  m.stamp_ns = r.headerStamp(&m.frame_id);
  m.height = r.read<std::uint32_t>();
  m.width = r.read<std::uint32_t>();
  const std::uint32_t n = r.length(13, "fields");  // a field takes at least 4 + 4 + 1 + 4 bytes
  m.fields.resize(n);
  for (PointField& f : m.fields) {
    f.name = r.string();
    f.offset = r.read<std::uint32_t>();
    f.datatype = r.read<std::uint8_t>();
    f.count = r.read<std::uint32_t>();
  }
  m.is_bigendian = r.read<std::uint8_t>() != 0;
  m.point_step = r.read<std::uint32_t>();
  m.row_step = r.read<std::uint32_t>();
  m.data = r.bytes();
  m.is_dense = r.read<std::uint8_t>() != 0;
  return m;
}

Odometry decodeOdometry(const std::uint8_t* data, std::size_t size, Serialization s) {
  FieldReader r(data, size, s, kOdometryType);
  Odometry m;
  m.stamp_ns = r.headerStamp(&m.frame_id);
  m.child_frame_id = r.string();
  m.pose = r.pose();  // pose.pose; its covariance and the twist follow and are not needed
  return m;
}

std::vector<TransformStamped> decodeTfMessage(const std::uint8_t* data, std::size_t size, Serialization s) {
  FieldReader r(data, size, s, kTfMessageType);
  const std::uint32_t n = r.length(4 + 4 + 4 + 4 + 56, "transforms");
  std::vector<TransformStamped> out(n);
  for (TransformStamped& t : out) {
    t.stamp_ns = r.headerStamp(&t.frame_id);
    t.child_frame_id = r.string();
    t.transform = r.pose();
  }
  return out;
}

}  // namespace bags
}  // namespace pcl_hfl
