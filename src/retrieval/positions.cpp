#include <pcl_hfl/retrieval/positions.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace retrieval {

namespace {

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    std::string f = line.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const auto b = f.find_first_not_of(" \t"), e = f.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? std::string() : f.substr(b, e - b + 1));
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

double parseNumber(const std::string& s, const std::string& where, const char* column) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || errno == ERANGE)
    throw FormatError(where + ": column '" + column + "' is not a number: '" + s + "'");
  return v;
}

}  // namespace

std::vector<PositionRecord> readPositionsCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  // Column order; defaults to name,x,y[,z] without a header.
  int c_name = 0, c_x = 1, c_y = 2, c_z = 3, c_run = -1, c_time = -1, c_loc = -1;
  bool first = true;
  std::vector<PositionRecord> records;
  std::unordered_set<std::string> seen;
  std::string line;
  for (std::size_t line_no = 1; std::getline(in, line); ++line_no) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos || line[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(line_no);
    const auto f = splitCsv(line);
    if (first && f[0] == "name") {
      c_name = c_x = c_y = c_z = -1;
      for (int i = 0; i < static_cast<int>(f.size()); ++i) {
        const std::string& h = f[i];
        int* slot = h == "name" ? &c_name : h == "x" ? &c_x : h == "y" ? &c_y : h == "z" ? &c_z
                  : h == "run" ? &c_run : h == "time" ? &c_time : h == "location" ? &c_loc : nullptr;
        if (!slot) throw FormatError(where + ": unknown column '" + h + "' (known: name,x,y,z,run,time,location)");
        *slot = i;
      }
      if (c_x < 0 || c_y < 0) throw FormatError(where + ": header needs the columns name, x and y");
      first = false;
      continue;
    }
    first = false;
    const int needed = std::max({c_name, c_x, c_y, c_run, c_time, c_loc}) + 1;
    if (static_cast<int>(f.size()) < needed)
      throw FormatError(where + ": expected at least " + std::to_string(needed) + " comma-separated fields, got " +
                        std::to_string(f.size()));
    PositionRecord r;
    r.name = f[c_name];
    if (r.name.empty()) throw FormatError(where + ": empty name");
    r.position.x = parseNumber(f[c_x], where, "x");
    r.position.y = parseNumber(f[c_y], where, "y");
    if (c_z >= 0 && c_z < static_cast<int>(f.size()) && !f[c_z].empty()) {
      r.position.z = parseNumber(f[c_z], where, "z");
      r.position.has_z = true;
    }
    if (c_run >= 0) r.run = f[c_run];
    if (c_time >= 0 && !f[c_time].empty()) r.time = parseNumber(f[c_time], where, "time");
    if (c_loc >= 0) r.location = f[c_loc];
    if (!seen.insert(r.name).second) throw FormatError(where + ": duplicate name '" + r.name + "'");
    records.push_back(std::move(r));
  }
  if (in.bad()) throw IOError("cannot read '" + path + "'");
  return records;
}

}  // namespace retrieval
}  // namespace pcl_hfl
