// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/bags/point_cloud2.h>

#include <cmath>
#include <cstring>
#include <initializer_list>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/limits.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace bags {
namespace {

std::size_t sizeOf(std::uint8_t datatype) {
  switch (datatype) {
    case 1: case 2: return 1;
    case 3: case 4: return 2;
    case 5: case 6: case 7: return 4;
    case 8: return 8;
    default: return 0;
  }
}

bool isInteger(std::uint8_t datatype) { return datatype >= 1 && datatype <= 6; }

template <typename T>
T load(const std::uint8_t* p, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, p, sizeof(T));
  if (swap)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

// One field's value as a double, whatever its type (checked by the caller).
double value(const std::uint8_t* p, std::uint8_t datatype, bool swap) {
  switch (datatype) {
    case 1: return load<std::int8_t>(p, false);
    case 2: return load<std::uint8_t>(p, false);
    case 3: return load<std::int16_t>(p, swap);
    case 4: return load<std::uint16_t>(p, swap);
    case 5: return load<std::int32_t>(p, swap);
    case 6: return load<std::uint32_t>(p, swap);
    case 7: return load<float>(p, swap);
    default: return load<double>(p, swap);
  }
}

const char* kFieldsOf = "sensor_msgs/PointCloud2: ";

std::string fieldList(const PointCloud2& c) {
  std::string s;
  // Field names come from the bag: control characters would break the one-line message (found by fuzz_ros_messages).
  for (const auto& f : c.fields) s += (s.empty() ? "" : " ") + io::clipped(f.name, 24);
  return s.size() > 80 ? s.substr(0, 80) + "..." : s;
}

// The first field named one of \p names, checked to lie inside a point record; nullptr when there is none.
const PointField* find(const PointCloud2& c, std::initializer_list<const char*> names) {
  for (const char* n : names)
    for (const auto& f : c.fields)
      if (f.name == n) {
        const std::size_t size = sizeOf(f.datatype);
        if (size == 0)
          throw FormatError(std::string(kFieldsOf) + "field '" + n + "' has datatype " + std::to_string(f.datatype));
        if (static_cast<std::uint64_t>(f.offset) + size > c.point_step)
          throw FormatError(std::string(kFieldsOf) + "field '" + n + "' at offset " + std::to_string(f.offset) +
                            " lies outside its " + std::to_string(c.point_step) + "-byte point_step");
        return &f;
      }
  return nullptr;
}

}  // namespace

io::PcdPointFields DecodedCloud::pcdFields() const {
  io::PcdPointFields f;
  if (!intensity.empty()) f.intensity = &intensity;
  if (!time.empty()) f.time = &time;
  if (!ring.empty()) f.label = &ring;
  return f;
}

DecodedCloud decodePointCloud2(const PointCloud2& c) {
  const PointField* axis[3] = {find(c, {"x"}), find(c, {"y"}), find(c, {"z"})};
  for (const PointField* a : axis) {
    if (!a) throw FormatError(std::string(kFieldsOf) + "no x, y and z fields (fields: " + fieldList(c) + ")");
    if (a->datatype != 7 && a->datatype != 8)
      throw FormatError(std::string(kFieldsOf) + "'" + a->name + "' is of datatype " + std::to_string(a->datatype) +
                        ", not FLOAT32 (7) or FLOAT64 (8)");
  }
  const PointField* intensity = find(c, {"intensity", "reflectivity"});
  const PointField* time = find(c, {"t", "time", "timestamp", "offset_time", "time_offset"});
  const PointField* ring = find(c, {"ring", "line"});

  const std::uint64_t w = c.width, h = c.height, step = c.point_step;
  const std::uint64_t points = w * h;
  if (points > kMaxPointsPerCloud)
    throw FormatError(std::string(kFieldsOf) + std::to_string(w) + " x " + std::to_string(h) + " points is too many");
  if (h > 1 && c.row_step < w * step)
    throw FormatError(std::string(kFieldsOf) + "row_step " + std::to_string(c.row_step) + " is shorter than width " +
                      std::to_string(w) + " x point_step " + std::to_string(step));
  // The last row needs width * point_step bytes; the rows before it row_step each (no overflow: all < 2^32).
  const std::uint64_t need = points == 0 ? 0 : (h - 1) * std::max<std::uint64_t>(c.row_step, w * step) + w * step;
  if (c.data.size() < need)
    throw FormatError(std::string(kFieldsOf) + "data holds " + std::to_string(c.data.size()) + " bytes, width " +
                      std::to_string(w) + " x height " + std::to_string(h) + " x point_step " + std::to_string(step) +
                      " needs " + std::to_string(need));

  // Byte order: the message's against this machine's.
  const std::uint16_t probe = 1;
  unsigned char first;
  std::memcpy(&first, &probe, 1);
  const bool swap = c.is_bigendian == (first == 1);

  // How the time field is read (see the header).
  const double stamp = toSeconds(c.stamp_ns);
  auto relativeTime = [&](double v) -> double {
    if (isInteger(time->datatype)) return v * 1e-9;
    if (time->datatype == 8 && std::abs(v) > 1e14) return v * 1e-9 - stamp;
    if (time->datatype == 8 && std::abs(v) > 1e8) return v - stamp;
    return v;
  };

  DecodedCloud out;
  out.num_in_message = static_cast<std::size_t>(points);
  out.points.resize(static_cast<Eigen::Index>(points), 3);
  if (intensity) out.intensity.reserve(points);
  if (time) out.time.reserve(points);
  std::vector<double> rings;
  if (ring) rings.reserve(points);
  const std::uint64_t row_step = h > 1 ? c.row_step : w * step;
  Eigen::Index n = 0;
  for (std::uint64_t r = 0; r < h; ++r)
    for (std::uint64_t col = 0; col < w; ++col) {
      const std::uint8_t* p = c.data.data() + r * row_step + col * step;
      float xyz[3];
      for (int a = 0; a < 3; ++a)
        xyz[a] = static_cast<float>(value(p + axis[a]->offset, axis[a]->datatype, swap));
      if (!(std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]))) {
        ++out.num_non_finite;
        continue;
      }
      out.points.row(n++) << xyz[0], xyz[1], xyz[2];
      if (intensity) out.intensity.push_back(static_cast<float>(value(p + intensity->offset, intensity->datatype, swap)));
      if (time) out.time.push_back(static_cast<float>(relativeTime(value(p + time->offset, time->datatype, swap))));
      if (ring) rings.push_back(value(p + ring->offset, ring->datatype, swap));
    }
  out.points.conservativeResize(n, 3);
  bool rings_fit = true;
  for (double v : rings) rings_fit = rings_fit && v >= 0 && v <= 255 && v == std::floor(v);
  if (rings_fit)
    for (double v : rings) out.ring.push_back(static_cast<std::uint8_t>(v));
  return out;
}

}  // namespace bags
}  // namespace pcl_hfl
