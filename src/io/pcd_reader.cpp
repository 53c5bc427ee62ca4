#include <pcl_hfl/io/pcd_reader.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include <sys/stat.h>

#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

namespace {

double readScalar(const std::uint8_t* p, std::uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
    case pcl::PCLPointField::UINT8: { std::uint8_t v; std::memcpy(&v, p, 1); return v; }
    case pcl::PCLPointField::INT16: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::UINT16: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::INT32: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::UINT32: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT32: { float v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

const pcl::PCLPointField& findField(const pcl::PCLPointCloud2& cloud, const char* name, const std::string& path) {
  for (const auto& f : cloud.fields)
    if (f.name == name) {
      if (f.datatype < pcl::PCLPointField::INT8 || f.datatype > pcl::PCLPointField::FLOAT64)
        throw FormatError("'" + path + "': field '" + name + "' has an unsupported type");
      return f;
    }
  throw FormatError("'" + path + "' has no field '" + std::string(name) + "'");
}

}  // namespace

LoadedCloud loadPointsPCD(const std::string& path, const PcdReadOptions& options) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw IOError("'" + path + "' is a directory");

  pcl::PCLPointCloud2 cloud;
  pcl::PCDReader reader;
  // PCL prints its own diagnostics to stderr; we report one line through the exception instead.
  const auto level = pcl::console::getVerbosityLevel();
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  int rc = -1;
  try {
    rc = reader.read(path, cloud);
  } catch (const std::exception& e) {
    pcl::console::setVerbosityLevel(level);
    throw FormatError("'" + path + "' is not a readable PCD file: " + e.what());
  }
  pcl::console::setVerbosityLevel(level);
  if (rc < 0) throw FormatError("'" + path + "' is not a readable PCD file");

  const pcl::PCLPointField* fields[3] = {&findField(cloud, "x", path), &findField(cloud, "y", path),
                                         &findField(cloud, "z", path)};
  const std::size_t n = static_cast<std::size_t>(cloud.width) * cloud.height;
  if (cloud.data.size() < n * cloud.point_step)
    throw FormatError("'" + path + "' is truncated");

  LoadedCloud out;
  out.num_in_file = n;
  std::vector<double> xyz;
  xyz.reserve(3 * n);
  double max_abs = 0.0;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* row = cloud.data.data() + i * cloud.point_step;
    double v[3];
    bool finite = true;
    for (int a = 0; a < 3; ++a) {
      v[a] = readScalar(row + fields[a]->offset, fields[a]->datatype);
      finite = finite && std::isfinite(v[a]) && std::isfinite(static_cast<float>(v[a]));
    }
    if (!finite) {
      ++out.num_non_finite;
      continue;
    }
    for (int a = 0; a < 3; ++a) {
      xyz.push_back(v[a]);
      max_abs = std::max(max_abs, std::abs(v[a]));
      lo[a] = std::min(lo[a], v[a]);
      hi[a] = std::max(hi[a], v[a]);
    }
  }
  const std::size_t m = xyz.size() / 3;
  if (m > 0 && max_abs > options.recentre_threshold) out.origin = (0.5 * (lo + hi)).array().round().matrix();
  out.points.resize(static_cast<Eigen::Index>(m), 3);
  for (std::size_t i = 0; i < m; ++i)
    for (int a = 0; a < 3; ++a) out.points(static_cast<Eigen::Index>(i), a) = static_cast<float>(xyz[3 * i + a] - out.origin[a]);
  return out;
}

}  // namespace io
}  // namespace pcl_hfl
