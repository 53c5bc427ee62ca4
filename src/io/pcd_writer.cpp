// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/pcd_writer.h>

#include <charconv>
#include <cstring>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace io {
namespace {

// One PCD field beside x y z: its name, type letter, size and the values it takes per point.
struct Field {
  const char* name;
  char type;
  std::size_t size;
  const void* values;
};

template <typename T>
void addField(std::vector<Field>* fields, const char* name, char type, const std::vector<T>* values, std::size_t n) {
  if (!values) return;
  if (values->size() != n)
    throw InvalidInputError(std::to_string(values->size()) + " values of '" + name + "' for " + std::to_string(n) +
                            " points");
  fields->push_back({name, type, sizeof(T), values->data()});
}

}  // namespace

std::string encodePointsPCD(const PointMatrix& points, const PcdPointFields& fields,
                            const std::vector<double>& viewpoint) {
  const std::size_t n = static_cast<std::size_t>(points.rows());
  std::vector<Field> extra;
  addField(&extra, "intensity", 'F', fields.intensity, n);
  addField(&extra, "t", 'F', fields.time, n);
  addField(&extra, "label", 'U', fields.label, n);
  std::size_t width = fields.width, height = fields.height;
  if (width == 0 && height == 0) {
    width = n;
    height = 1;
  }
  if (width * height != n)
    throw InvalidInputError("a PCD of " + std::to_string(width) + " x " + std::to_string(height) + " holds " +
                            std::to_string(width * height) + " points, not " + std::to_string(n));
  if (viewpoint.size() != 7) throw InvalidInputError("a PCD viewpoint has 7 numbers");
  std::string vp;
  for (double v : viewpoint) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof(buf), v);
    vp += (vp.empty() ? "" : " ") + std::string(buf, r.ptr);
  }
  std::string names = "x y z", sizes = "4 4 4", types = "F F F", counts = "1 1 1";
  std::size_t record = 3 * sizeof(float);
  for (const Field& f : extra) {
    names += std::string(" ") + f.name;
    sizes += " " + std::to_string(f.size);
    types += std::string(" ") + f.type;
    counts += " 1";
    record += f.size;
  }
  std::string out = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " + names + "\nSIZE " + sizes +
                    "\nTYPE " + types + "\nCOUNT " + counts + "\nWIDTH " + std::to_string(width) + "\nHEIGHT " +
                    std::to_string(height) + "\nVIEWPOINT " + vp + "\nPOINTS " + std::to_string(n) + "\nDATA binary\n";
  const std::size_t head = out.size();
  out.resize(head + n * record);
  char* p = &out[head];
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Index r = static_cast<Eigen::Index>(i);
    const float xyz[3] = {points(r, 0), points(r, 1), points(r, 2)};
    std::memcpy(p, xyz, sizeof xyz);
    p += sizeof xyz;
    for (const Field& f : extra) {
      std::memcpy(p, static_cast<const char*>(f.values) + i * f.size, f.size);
      p += f.size;
    }
  }
  return out;
}

void writePointsPCD(const std::string& path, const PointMatrix& points, const PcdPointFields& fields,
                    const std::vector<double>& viewpoint) {
  writeFileAtomically(path, encodePointsPCD(points, fields, viewpoint));
}

}  // namespace io
}  // namespace pcl_hfl
