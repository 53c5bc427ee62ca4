#include <pcl_hfl/io/pcd_writer.h>

#include <charconv>
#include <cstring>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace io {

std::string encodePointsPCD(const PointMatrix& points, const std::vector<float>* intensity,
                            const std::vector<double>& viewpoint) {
  const std::size_t n = static_cast<std::size_t>(points.rows());
  if (intensity && intensity->size() != n)
    throw InvalidInputError(std::to_string(intensity->size()) + " intensities for " + std::to_string(n) + " points");
  if (viewpoint.size() != 7) throw InvalidInputError("a PCD viewpoint has 7 numbers");
  std::string vp;
  for (double v : viewpoint) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof(buf), v);
    vp += (vp.empty() ? "" : " ") + std::string(buf, r.ptr);
  }
  const bool with_i = intensity != nullptr;
  std::string out = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z" +
                    std::string(with_i ? " intensity" : "") + "\nSIZE 4 4 4" + (with_i ? " 4" : "") +
                    "\nTYPE F F F" + (with_i ? " F" : "") + "\nCOUNT 1 1 1" + (with_i ? " 1" : "") +
                    "\nWIDTH " + std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT " + vp + "\nPOINTS " + std::to_string(n) +
                    "\nDATA binary\n";
  const std::size_t head = out.size(), stride = with_i ? 4 : 3;
  out.resize(head + n * stride * sizeof(float));
  char* p = &out[head];
  for (std::size_t i = 0; i < n; ++i) {
    const float row[4] = {points(static_cast<Eigen::Index>(i), 0), points(static_cast<Eigen::Index>(i), 1),
                          points(static_cast<Eigen::Index>(i), 2), with_i ? (*intensity)[i] : 0.0f};
    std::memcpy(p, row, stride * sizeof(float));
    p += stride * sizeof(float);
  }
  return out;
}

void writePointsPCD(const std::string& path, const PointMatrix& points, const std::vector<float>* intensity,
                    const std::vector<double>& viewpoint) {
  writeFileAtomically(path, encodePointsPCD(points, intensity, viewpoint));
}

}  // namespace io
}  // namespace pcl_hfl
