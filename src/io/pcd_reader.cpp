// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/pcd_reader.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <cstring>
#include <limits>
#include <type_traits>
#include <vector>

#include <sys/stat.h>

#include <pcl/PCLPointField.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/limits.h>

#include "io/reader_guard.h"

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

/** What validatePcd learnt from the header: how to find every point's values in the data. */
struct PcdLayout {
  struct Field {
    std::string name;
    std::uint8_t datatype;  // a pcl::PCLPointField type; 0 for one PCL has not (64-bit integers)
    std::size_t offset;     // bytes into a binary record
    std::size_t token;      // index of its first value on an ascii line
    std::size_t bytes;      // SIZE x COUNT: one point's values of this field
  };
  std::vector<Field> fields;
  std::string data_kind;
  std::size_t point_step = 0;
  std::uint64_t points = 0;
  std::uint64_t data_offset = 0;
  std::uint64_t data_bytes = 0;  ///< points x point_step: what binary data holds, what LZF must decompress to
  std::uint64_t lzf_offset = 0, lzf_bytes = 0;  ///< binary_compressed: where the LZF data lies

  /** The field x, y or z; \throws FormatError if absent or of a type PCL cannot hold. */
  const Field& field(const char* name, const std::string& path) const {
    for (const auto& f : fields)
      if (f.name == name) {
        if (f.datatype == 0) throw FormatError("'" + path + "': field '" + f.name + "' has an unsupported type");
        return f;
      }
    throw FormatError("'" + path + "' has no field '" + std::string(name) + "'");
  }
};

std::uint8_t datatypeOf(const std::string& size, const std::string& type) {
  const int s = size[0] - '0';
  if (type == "F") return s == 8 ? pcl::PCLPointField::FLOAT64 : s == 4 ? pcl::PCLPointField::FLOAT32 : 0;
  const bool u = type == "U";
  switch (s) {
    case 1: return u ? pcl::PCLPointField::UINT8 : pcl::PCLPointField::INT8;
    case 2: return u ? pcl::PCLPointField::UINT16 : pcl::PCLPointField::INT16;
    case 4: return u ? pcl::PCLPointField::UINT32 : pcl::PCLPointField::INT32;
    default: return 0;  // 64-bit integers: PCL has no such field type
  }
}

/** The keys of a PCD header, in the order the format lists them. */
constexpr const char* kHeaderKeys[] = {"VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
                                       "VIEWPOINT", "POINTS", "DATA"};

/** PCL 1.13's reader can crash on garbage or truncated files and allocates what a header claims, so the header is
 *  checked first, every claim against the file's size, and ascii data line by line (PCL skips a line whose value
 *  count disagrees with the header and keeps zeros in its place). Messages name the file and the line or offset. */
PcdLayout validatePcd(const std::string& path, std::uint64_t file_size) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  const auto fail = [&](const std::string& why) -> void {
    throw FormatError("'" + path + "' is not a valid PCD file: " + why);
  };
  std::map<std::string, std::vector<std::string>> header;
  std::map<std::string, std::size_t> header_line;
  std::string line;
  PcdLayout layout;
  std::size_t line_no = 0;
  constexpr std::size_t kMaxHeaderLine = 65536;
  while (layout.data_kind.empty()) {
    line.clear();
    ++line_no;
    for (int c; (c = in.get()) != '\n';) {  // bounded: a binary file without newlines is not read whole
      if (c == EOF) {
        if (line.empty()) fail("header ends before DATA");
        break;
      }
      if (line.size() == kMaxHeaderLine) fail("header line " + std::to_string(line_no) + " is too long");
      line.push_back(static_cast<char>(c));
    }
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string key, tok;
    ss >> key;
    std::vector<std::string> values;
    while (ss >> tok) values.push_back(tok);
    if (std::find(std::begin(kHeaderKeys), std::end(kHeaderKeys), key) == std::end(kHeaderKeys))
      fail("unknown header line " + std::to_string(line_no) + " '" + clipped(key) + "'");
    const std::string name = key == "COLUMNS" ? "FIELDS" : key;
    // PCL reads the header line by line: a repeated FIELDS resets the field types it read before, so a key given
    // twice would be read one way here and another way by PCL.
    if (header_line.count(name))
      fail("header line " + std::to_string(line_no) + " repeats " + name + " (line " +
           std::to_string(header_line[name]) + ")");
    if (key == "DATA") layout.data_kind = values.empty() ? "?" : values[0];
    header[name] = values;
    header_line[name] = line_no;
  }
  // The order PCL needs to lay the fields out (it refuses or misreads the others): FIELDS, SIZE, TYPE, COUNT; POINTS
  // after FIELDS.
  const char* order[] = {"FIELDS", "SIZE", "TYPE", "COUNT"};
  for (std::size_t i = 1; i < 4; ++i)
    if (header_line.count(order[i]) && header_line.count(order[i - 1]) && header_line[order[i]] < header_line[order[i - 1]])
      fail(std::string(order[i]) + " (line " + std::to_string(header_line[order[i]]) + ") comes before " + order[i - 1] +
           " (line " + std::to_string(header_line[order[i - 1]]) + ")");
  if (header_line.count("POINTS") && header_line.count("FIELDS") && header_line["POINTS"] < header_line["FIELDS"])
    fail("POINTS (line " + std::to_string(header_line["POINTS"]) + ") comes before FIELDS");
  const std::uint64_t data_offset = in.eof() ? file_size : static_cast<std::uint64_t>(in.tellg());
  in.clear();
  // PCL's readHeader does not stop at DATA: it reads on while lines are empty, comments or header keys (matched by
  // prefix), so a key there (a second header at the start of binary data, a fuzz finding) changes what PCL reads and
  // not what the streaming reader reads. Refused.
  for (std::size_t n = line_no + 1; in; ++n) {
    line.clear();
    for (int c; (c = in.get()) != '\n' && c != EOF;)
      if (line.size() < 64) line.push_back(static_cast<char>(c));  // a key is in the first few bytes
    if (line.empty()) continue;
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    if (!key.empty() && key[0] == '#') continue;
    const auto known = std::find_if(std::begin(kHeaderKeys), std::end(kHeaderKeys),
                                    [&](const char* k) { return key.rfind(k, 0) == 0; });
    if (known == std::end(kHeaderKeys)) break;
    if (std::string(*known) == "VERSION") continue;  // PCL skips it, as a comment
    fail("line " + std::to_string(n) + ", after DATA, starts with " + *known + ": PCL would read it as header");
  }
  in.clear();
  in.seekg(static_cast<std::streamoff>(data_offset));
  for (const char* k : {"FIELDS", "SIZE", "TYPE", "WIDTH", "POINTS"})
    if (!header.count(k) || header[k].empty()) fail(std::string("missing ") + k);
  // A count of the header: decimal digits, at most `max`.
  const auto parseCount = [&](const std::string& key, const std::string& v, std::uint64_t max) {
    const std::string where = key + " '" + clipped(v) + "' (line " + std::to_string(header_line[key]) + ")";
    if (v.empty() || v.find_first_not_of("0123456789") != std::string::npos) fail(where + " is not a count");
    errno = 0;
    const unsigned long long n = std::strtoull(v.c_str(), nullptr, 10);
    if (errno == ERANGE || n > max) fail(where + " exceeds " + std::to_string(max));
    return static_cast<std::uint64_t>(n);
  };
  const std::size_t nf = header["FIELDS"].size();
  if (header["SIZE"].size() != nf || header["TYPE"].size() != nf || (header.count("COUNT") && header["COUNT"].size() != nf))
    fail("FIELDS, SIZE, TYPE and COUNT disagree");
  std::uint64_t point_step = 0, values_per_point = 0;
  for (std::size_t i = 0; i < nf; ++i) {
    const std::string& sz = header["SIZE"][i];
    const std::string& ty = header["TYPE"][i];
    if (sz != "1" && sz != "2" && sz != "4" && sz != "8") fail("bad SIZE " + clipped(sz));
    if (ty != "I" && ty != "U" && ty != "F") fail("bad TYPE " + clipped(ty));
    const std::uint64_t count = header.count("COUNT") ? parseCount("COUNT", header["COUNT"][i], 1u << 20) : 1;
    if (count < 1) fail("COUNT 0 for field '" + clipped(header["FIELDS"][i]) + "'");
    layout.fields.push_back({header["FIELDS"][i], datatypeOf(sz, ty), static_cast<std::size_t>(point_step),
                             static_cast<std::size_t>(values_per_point), static_cast<std::size_t>((sz[0] - '0') * count)});
    point_step += static_cast<std::uint64_t>(sz[0] - '0') * count;
    values_per_point += count;
  }
  if (point_step > 0xffffffffu) fail("a point of " + std::to_string(point_step) + " bytes");
  const std::uint64_t points = parseCount("POINTS", header["POINTS"][0], kMaxPointsPerCloud);
  const std::uint64_t width = parseCount("WIDTH", header["WIDTH"][0], kMaxPointsPerCloud);
  const std::uint64_t height =
      header.count("HEIGHT") && !header["HEIGHT"].empty() ? parseCount("HEIGHT", header["HEIGHT"][0], kMaxPointsPerCloud) : 1;
  if (width * height != points) fail("WIDTH x HEIGHT differs from POINTS");
  layout.data_bytes = points * point_step;
  layout.point_step = static_cast<std::size_t>(point_step);
  layout.points = points;
  layout.data_offset = data_offset;
  const std::uint64_t available = file_size - std::min(file_size, data_offset);
  const auto truncated = [&](std::uint64_t needed) {
    throw FormatError("'" + path + "' is truncated: POINTS " + std::to_string(points) + " needs " +
                      (layout.data_kind == "ascii" ? "at least " : "") + std::to_string(needed) + " bytes of " +
                      layout.data_kind + " data after offset " + std::to_string(data_offset) + ", the file has " +
                      std::to_string(available));
  };
  if (layout.data_kind == "binary") {
    if (available < layout.data_bytes) truncated(layout.data_bytes);
  } else if (layout.data_kind == "binary_compressed") {
    std::uint32_t sizes[2] = {0, 0};  // compressed, uncompressed
    if (available < 8 || !in.read(reinterpret_cast<char*>(sizes), sizeof(sizes))) truncated(8);
    if (available - 8 < sizes[0]) truncated(8 + static_cast<std::uint64_t>(sizes[0]));
    if (sizes[1] != layout.data_bytes)
      fail("its compressed data holds " + std::to_string(sizes[1]) + " bytes, POINTS x point size is " +
           std::to_string(layout.data_bytes));
    // An LZF back reference of 3 bytes expands to at most 264: a larger claim is not LZF data.
    if (sizes[1] > 88 * static_cast<std::uint64_t>(sizes[0]))
      fail("LZF cannot expand " + std::to_string(sizes[0]) + " bytes to " + std::to_string(sizes[1]));
    layout.lzf_offset = data_offset + 8;
    layout.lzf_bytes = sizes[0];
  } else if (layout.data_kind == "ascii") {
    // Every value takes a digit and a separator (the last one may lack its newline).
    if (points > 0 && available + 1 < 2 * points * values_per_point) truncated(2 * points * values_per_point - 1);
    std::uint64_t rows = 0;
    while (std::getline(in, line)) {
      ++line_no;
      // PCL splits values at spaces, tabs and CRs only; a stream would also split at \v and \f, so the readers
      // would disagree on such a line (a fuzz finding): refused.
      if (line.find_first_of("\v\f") != std::string::npos)
        fail("line " + std::to_string(line_no) +
             " holds a vertical tab or form feed (values are separated by spaces or tabs)");
      std::istringstream ss(line);
      std::uint64_t n = 0;
      for (std::string tok; ss >> tok; ++n) {
        char* end = nullptr;
        std::strtod(tok.c_str(), &end);
        if (end == tok.c_str() || *end != '\0')
          fail("line " + std::to_string(line_no) + ": '" + clipped(tok) + "' is not a number");
      }
      if (n == 0) continue;  // PCL skips empty lines
      if (n != values_per_point)
        fail("line " + std::to_string(line_no) + " holds " + std::to_string(n) + " values, FIELDS and COUNT say " +
             std::to_string(values_per_point));
      if (++rows > points) fail("line " + std::to_string(line_no) + ": more data lines than POINTS " + std::to_string(points));
    }
    if (rows < points) truncated(2 * points * values_per_point - 1);
  } else {
    fail("unknown DATA '" + clipped(layout.data_kind) + "'");
  }
  return layout;
}

PcdLayout checkedLayout(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw IOError("'" + path + "' is a directory");
  return validatePcd(path, static_cast<std::uint64_t>(st.st_size));
}

/** LZF, the codec of binary_compressed data: a control byte below 32 is followed by that many + 1 literal bytes; any
 *  other is a back reference, of length (ctrl >> 5) + 2 (a length field of 7 adds the next byte) at distance
 *  ((ctrl & 31) << 8) + the next byte + 1 behind the output's end. \return false unless the input decodes, within
 *  bounds, to exactly \p out_size bytes. */
bool lzfDecompress(const std::uint8_t* in, std::size_t in_size, std::uint8_t* out, std::size_t out_size) {
  const std::uint8_t* const in_end = in + in_size;
  std::size_t o = 0;
  while (in < in_end) {
    std::size_t ctrl = *in++;
    if (ctrl < 32) {
      const std::size_t len = ctrl + 1;
      if (static_cast<std::size_t>(in_end - in) < len || out_size - o < len) return false;
      std::memcpy(out + o, in, len);
      in += len;
      o += len;
    } else {
      std::size_t len = ctrl >> 5;
      if (len == 7) {
        if (in == in_end) return false;
        len += *in++;
      }
      if (in == in_end) return false;
      const std::size_t distance = ((ctrl & 31) << 8) + *in++ + 1;
      len += 2;
      if (distance > o || out_size - o < len) return false;
      for (std::size_t i = 0; i < len; ++i, ++o) out[o] = out[o - distance];  // may overlap its own output
    }
  }
  return o == out_size;
}

bool isNan(const std::string& token) {
  const auto lower = [&](std::size_t i) { return std::tolower(static_cast<unsigned char>(token[i])); };
  return token.size() == 3 && lower(0) == 'n' && lower(1) == 'a' && lower(2) == 'n';
}

/** An ascii value as PCL 1.13 stores it in a field of type T: "nan" in any case is T's quiet NaN (0 for integers),
 *  anything else is streamed into T (8-bit types through int) in the classic locale, falling back to atof. */
template <typename T>
double asciiValueAs(const std::string& token, std::istringstream& is) {
  using Read = std::conditional_t<sizeof(T) == 1, int, T>;
  if (isNan(token)) return static_cast<double>(std::numeric_limits<T>::quiet_NaN());
  is.clear();
  is.str(token);
  Read v{};
  if (is >> v) return static_cast<double>(static_cast<T>(v));
  const double d = std::atof(token.c_str());
  if constexpr (std::is_floating_point_v<T>) {
    return static_cast<double>(static_cast<T>(d));
  } else {  // PCL's cast is undefined beyond the type's range; here it is 0
    const bool fits = std::isfinite(d) && d >= static_cast<double>(std::numeric_limits<Read>::min()) &&
                      d <= static_cast<double>(std::numeric_limits<Read>::max());
    return fits ? static_cast<double>(static_cast<T>(static_cast<Read>(d))) : 0.0;
  }
}

double asciiValue(const std::string& token, std::uint8_t datatype, std::istringstream& is) {
  switch (datatype) {
    case pcl::PCLPointField::INT8: return asciiValueAs<std::int8_t>(token, is);
    case pcl::PCLPointField::UINT8: return asciiValueAs<std::uint8_t>(token, is);
    case pcl::PCLPointField::INT16: return asciiValueAs<std::int16_t>(token, is);
    case pcl::PCLPointField::UINT16: return asciiValueAs<std::uint16_t>(token, is);
    case pcl::PCLPointField::INT32: return asciiValueAs<std::int32_t>(token, is);
    case pcl::PCLPointField::UINT32: return asciiValueAs<std::uint32_t>(token, is);
    case pcl::PCLPointField::FLOAT32: return asciiValueAs<float>(token, is);
    case pcl::PCLPointField::FLOAT64: return asciiValueAs<double>(token, is);
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

/** Hands \p add the x, y, z of every point, in file order, each value as PCL 1.13's reader stores it in its field's
 *  type: the one decoder of loadPointsPCD and streamPointsPCD. binary data is read \p chunk_points records at a
 *  time; binary_compressed data (field after field, LZF) is decompressed whole. */
template <typename Add>
void decodePoints(const std::string& path, const PcdLayout& layout, std::size_t chunk_points, Add&& add) {
  const PcdLayout::Field* f[3] = {&layout.field("x", path), &layout.field("y", path), &layout.field("z", path)};
  const auto n = static_cast<std::size_t>(layout.points);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  if (layout.data_kind == "binary_compressed") {
    if (n == 0) return;
    std::vector<std::uint8_t> lzf(static_cast<std::size_t>(layout.lzf_bytes)), data(static_cast<std::size_t>(layout.data_bytes));
    in.seekg(static_cast<std::streamoff>(layout.lzf_offset));
    if (!in.read(reinterpret_cast<char*>(lzf.data()), static_cast<std::streamsize>(lzf.size())) ||
        !lzfDecompress(lzf.data(), lzf.size(), data.data(), data.size()))
      throw FormatError("'" + path + "' is not a readable PCD file: its LZF data (" + std::to_string(layout.lzf_bytes) +
                        " bytes at offset " + std::to_string(layout.lzf_offset) + ") does not decompress to " +
                        std::to_string(layout.data_bytes) + " bytes");
    // Field i's values of all points lie together, behind those of the fields before it: at n x its record offset.
    for (std::size_t i = 0; i < n; ++i) {
      double v[3];
      for (int a = 0; a < 3; ++a) v[a] = readScalar(data.data() + n * f[a]->offset + i * f[a]->bytes, f[a]->datatype);
      add(v);
    }
    return;
  }
  in.seekg(static_cast<std::streamoff>(layout.data_offset));
  if (layout.data_kind == "binary") {
    chunk_points = std::max<std::size_t>(1, std::min(chunk_points, n));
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
    return;
  }
  // ascii: one point per line, one token per field element (validatePcd checked every line's count)
  std::string line;
  std::vector<std::string> tokens;
  std::istringstream number;
  number.imbue(std::locale::classic());
  for (std::size_t done = 0; done < n && std::getline(in, line);) {
    std::istringstream ss(line);
    tokens.clear();
    for (std::string t; ss >> t;) tokens.push_back(t);
    if (tokens.empty()) continue;
    double v[3];
    for (int a = 0; a < 3; ++a) {
      if (f[a]->token >= tokens.size()) throw FormatError("'" + path + "': short ascii line " + std::to_string(done + 1));
      v[a] = asciiValue(tokens[f[a]->token], f[a]->datatype, number);
    }
    add(v);
    ++done;
  }
}

LoadedCloud readPoints(const std::string& path, const PcdReadOptions& options) {
  const PcdLayout layout = checkedLayout(path);
  LoadedCloud out;
  out.num_in_file = static_cast<std::size_t>(layout.points);
  std::vector<double> xyz;
  xyz.reserve(3 * out.num_in_file);
  double max_abs = 0.0;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  decodePoints(path, layout, std::size_t(1) << 16, [&](const double v[3]) {
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(v[a]) || !std::isfinite(static_cast<float>(v[a]))) {
        ++out.num_non_finite;
        return;
      }
    for (int a = 0; a < 3; ++a) {
      xyz.push_back(v[a]);
      max_abs = std::max(max_abs, std::abs(v[a]));
      lo[a] = std::min(lo[a], v[a]);
      hi[a] = std::max(hi[a], v[a]);
    }
  });
  const std::size_t m = xyz.size() / 3;
  if (m > 0 && max_abs > options.recentre_threshold) out.origin = (0.5 * (lo + hi)).array().round().matrix();
  out.points.resize(static_cast<Eigen::Index>(m), 3);
  for (std::size_t i = 0; i < m; ++i)
    for (int a = 0; a < 3; ++a) out.points(static_cast<Eigen::Index>(i), a) = static_cast<float>(xyz[3 * i + a] - out.origin[a]);
  return out;
}

}  // namespace

LoadedCloud loadPointsPCD(const std::string& path, const PcdReadOptions& options) {
  return guardReader("'" + path + "'", [&] { return readPoints(path, options); });
}

std::size_t streamPointsPCD(const std::string& path, std::size_t chunk_points,
                            const std::function<void(const std::vector<Eigen::Vector3d>&)>& chunk) {
  // Not guarded: the caller's exceptions from `chunk` pass as they are.
  const PcdLayout layout = checkedLayout(path);
  chunk_points = std::max<std::size_t>(chunk_points, 1);
  std::vector<Eigen::Vector3d> buffer;
  // Buffers hold at most the file's points: POINTS and the point size are bounded by the file, a chunk size is not.
  buffer.reserve(std::min<std::size_t>({chunk_points, static_cast<std::size_t>(layout.points), 1 << 20}));
  decodePoints(path, layout, chunk_points, [&](const double v[3]) {
    if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]))) return;
    buffer.emplace_back(v[0], v[1], v[2]);
    if (buffer.size() == chunk_points) {
      chunk(buffer);
      buffer.clear();
    }
  });
  if (!buffer.empty()) chunk(buffer);
  return static_cast<std::size_t>(layout.points);
}

PcdInfo readPcdInfo(const std::string& path) {
  return guardReader("'" + path + "'", [&] {
    const PcdLayout layout = checkedLayout(path);
    return PcdInfo{layout.data_kind, static_cast<std::size_t>(layout.points), layout.data_offset, layout.point_step};
  });
}

}  // namespace io
}  // namespace pcl_hfl
