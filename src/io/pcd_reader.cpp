#include <pcl_hfl/io/pcd_reader.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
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

/** What the header says about the data (so a file can be streamed without PCL, whose readHeader allocates the data). */
struct PcdLayout {
  struct Field {
    std::string name;
    std::uint8_t datatype;
    std::size_t offset;  // bytes into a binary record
    std::size_t token;   // index of its first value on an ascii line
  };
  std::vector<Field> fields;
  std::size_t point_step = 0;
  std::uint64_t points = 0;
  std::string data;
  std::uint64_t data_offset = 0;

  const Field& field(const char* name, const std::string& path) const {
    for (const auto& f : fields)
      if (f.name == name) return f;
    throw FormatError("'" + path + "' has no field '" + std::string(name) + "'");
  }
};

std::uint8_t datatypeOf(const std::string& size, const std::string& type) {
  const int s = std::stoi(size);
  if (type == "F") return s == 8 ? pcl::PCLPointField::FLOAT64 : s == 4 ? pcl::PCLPointField::FLOAT32 : 0;
  const bool u = type == "U";
  switch (s) {
    case 1: return u ? pcl::PCLPointField::UINT8 : pcl::PCLPointField::INT8;
    case 2: return u ? pcl::PCLPointField::UINT16 : pcl::PCLPointField::INT16;
    case 4: return u ? pcl::PCLPointField::UINT32 : pcl::PCLPointField::INT32;
    default: return 0;  // 64-bit integers: PCL has no such field type
  }
}

/** PCL 1.13's reader can crash on garbage or truncated files, so the header and the data size are checked first. */
PcdLayout validatePcd(const std::string& path, std::uint64_t file_size) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  const auto fail = [&](const std::string& why) { throw FormatError("'" + path + "' is not a valid PCD file: " + why); };
  std::map<std::string, std::vector<std::string>> header;
  std::string line;
  std::string data_kind;
  while (data_kind.empty()) {
    if (!std::getline(in, line)) fail("header ends before DATA");
    if (line.size() > 65536) fail("header line too long");
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string key, tok;
    ss >> key;
    std::vector<std::string> values;
    while (ss >> tok) values.push_back(tok);
    static const char* known[] = {"VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
                                  "VIEWPOINT", "POINTS", "DATA"};
    if (std::find(std::begin(known), std::end(known), key) == std::end(known)) fail("unknown header line '" + key + "'");
    if (key == "DATA") data_kind = values.empty() ? "?" : values[0];
    header[key == "COLUMNS" ? "FIELDS" : key] = values;
  }
  const std::uint64_t data_offset = static_cast<std::uint64_t>(in.tellg());
  for (const char* k : {"FIELDS", "SIZE", "TYPE", "WIDTH", "POINTS"})
    if (!header.count(k) || header[k].empty()) fail(std::string("missing ") + k);
  const std::size_t nf = header["FIELDS"].size();
  if (header["SIZE"].size() != nf || header["TYPE"].size() != nf || (header.count("COUNT") && header["COUNT"].size() != nf))
    fail("FIELDS, SIZE, TYPE and COUNT disagree");
  PcdLayout layout;
  std::uint64_t point_step = 0;
  std::size_t token = 0;
  for (std::size_t i = 0; i < nf; ++i) {
    const std::string& sz = header["SIZE"][i];
    const std::string& ty = header["TYPE"][i];
    if (sz != "1" && sz != "2" && sz != "4" && sz != "8") fail("bad SIZE " + sz);
    if (ty != "I" && ty != "U" && ty != "F") fail("bad TYPE " + ty);
    const long count = header.count("COUNT") ? std::atol(header["COUNT"][i].c_str()) : 1;
    if (count < 1) fail("bad COUNT");
    layout.fields.push_back({header["FIELDS"][i], datatypeOf(sz, ty), static_cast<std::size_t>(point_step), token});
    point_step += static_cast<std::uint64_t>(std::stoul(sz)) * static_cast<std::uint64_t>(count);
    token += static_cast<std::size_t>(count);
  }
  const auto parseCount = [&](const std::string& k) {
    const std::string& v = header[k][0];
    if (v.empty() || v.find_first_not_of("0123456789") != std::string::npos) fail("bad " + k + " '" + v + "'");
    return std::stoull(v);
  };
  const std::uint64_t points = parseCount("POINTS");
  const std::uint64_t width = parseCount("WIDTH");
  const std::uint64_t height = header.count("HEIGHT") && !header["HEIGHT"].empty() ? parseCount("HEIGHT") : 1;
  if (width * height != points) fail("WIDTH x HEIGHT differs from POINTS");
  if (data_kind == "binary") {
    if (file_size < data_offset + points * point_step) throw FormatError("'" + path + "' is truncated");
  } else if (data_kind == "binary_compressed") {
    std::uint32_t sizes[2] = {0, 0};
    if (!in.read(reinterpret_cast<char*>(sizes), sizeof(sizes))) throw FormatError("'" + path + "' is truncated");
    if (file_size < data_offset + 8 + sizes[0] || sizes[1] != points * point_step)
      throw FormatError("'" + path + "' is truncated or corrupt");
  } else if (data_kind != "ascii") {
    fail("unknown DATA '" + data_kind + "'");
  }
  layout.point_step = static_cast<std::size_t>(point_step);
  layout.points = points;
  layout.data = data_kind;
  layout.data_offset = data_offset;
  return layout;
}

PcdLayout checkedValidate(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw IOError("'" + path + "' is a directory");
  return validatePcd(path, static_cast<std::uint64_t>(st.st_size));
}

}  // namespace

LoadedCloud loadPointsPCD(const std::string& path, const PcdReadOptions& options) {
  checkedValidate(path);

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

std::size_t streamPointsPCD(const std::string& path, std::size_t chunk_points,
                            const std::function<void(const std::vector<Eigen::Vector3d>&)>& chunk) {
  const PcdLayout layout = checkedValidate(path);
  chunk_points = std::max<std::size_t>(chunk_points, 1);
  std::vector<Eigen::Vector3d> buffer;
  buffer.reserve(std::min<std::size_t>(chunk_points, 1 << 20));
  const auto add = [&](const double v[3]) {
    if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]))) return;
    buffer.emplace_back(v[0], v[1], v[2]);
    if (buffer.size() == chunk_points) {
      chunk(buffer);
      buffer.clear();
    }
  };
  const auto n = static_cast<std::size_t>(layout.points);
  if (layout.data == "binary_compressed") {  // decompressed whole, then handed out in chunks
    const LoadedCloud cloud = loadPointsPCD(path, PcdReadOptions());
    for (Eigen::Index i = 0; i < cloud.points.rows(); ++i) {
      const double v[3] = {cloud.points(i, 0) + cloud.origin.x(), cloud.points(i, 1) + cloud.origin.y(),
                           cloud.points(i, 2) + cloud.origin.z()};
      add(v);
    }
  } else {
    const PcdLayout::Field* f[3] = {&layout.field("x", path), &layout.field("y", path), &layout.field("z", path)};
    for (const auto* field : f)
      if (field->datatype == 0) throw FormatError("'" + path + "': field '" + field->name + "' has an unsupported type");
    std::ifstream in(path, std::ios::binary);
    in.seekg(static_cast<std::streamoff>(layout.data_offset));
    if (layout.data == "binary") {
      std::vector<std::uint8_t> rows(chunk_points * layout.point_step);
      for (std::size_t done = 0; done < n;) {
        const std::size_t take = std::min(chunk_points, n - done);
        if (!in.read(reinterpret_cast<char*>(rows.data()), static_cast<std::streamsize>(take * layout.point_step)))
          throw FormatError("'" + path + "' is truncated");
        for (std::size_t i = 0; i < take; ++i) {
          double v[3];
          for (int a = 0; a < 3; ++a) v[a] = readScalar(rows.data() + i * layout.point_step + f[a]->offset, f[a]->datatype);
          add(v);
        }
        done += take;
      }
    } else {  // ascii: one point per line, one token per field element
      std::string line;
      std::vector<std::string> tokens;
      for (std::size_t done = 0; done < n && std::getline(in, line);) {
        std::istringstream ss(line);
        tokens.clear();
        for (std::string t; ss >> t;) tokens.push_back(t);
        if (tokens.empty()) continue;
        double v[3];
        for (int a = 0; a < 3; ++a) {
          if (f[a]->token >= tokens.size()) throw FormatError("'" + path + "': short ascii line " + std::to_string(done + 1));
          v[a] = std::strtod(tokens[f[a]->token].c_str(), nullptr);
        }
        add(v);
        ++done;
      }
    }
  }
  if (!buffer.empty()) chunk(buffer);
  return n;
}

}  // namespace io
}  // namespace pcl_hfl
