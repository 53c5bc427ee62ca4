// SPDX-License-Identifier: BSD-3-Clause
#include "io/csv.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>

#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

std::vector<std::string> splitFields(const std::string& line) {
  std::vector<std::string> out;
  for (std::size_t start = 0;;) {
    const std::size_t comma = line.find(',', start);
    out.push_back(trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

std::string joined(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

}  // namespace

CsvColumns::CsvColumns(std::vector<std::string> known, std::vector<std::string> positional,
                       std::vector<std::string> required)
    : known_(std::move(known)), columns_(std::move(positional)), required_(std::move(required)) {}

void CsvColumns::setHeader(const std::vector<std::string>& fields, const std::string& where) {
  std::set<std::string> seen;
  for (const auto& f : fields) {
    if (std::find(known_.begin(), known_.end(), f) == known_.end())
      throw FormatError(where + ": unknown column '" + clipped(f) + "' (known: " + joined(known_) + ")");
    if (!seen.insert(f).second) throw FormatError(where + ": column '" + f + "' appears twice");
  }
  for (const auto& need : required_)
    if (std::find(fields.begin(), fields.end(), need) == fields.end())
      throw FormatError(where + ": the header lacks the column '" + need + "' (required: " + joined(required_) + ")");
  columns_ = fields;
}

void CsvColumns::checkRow(const std::vector<std::string>& row, const std::string& where) const {
  std::size_t needed = 0;
  for (const auto& need : required_) needed = std::max(needed, static_cast<std::size_t>(indexOf(need)) + 1);
  if (row.size() < needed || row.size() > columns_.size())
    throw FormatError(where + ": " + std::to_string(row.size()) + " fields, expected " +
                      (needed == columns_.size() ? std::to_string(needed) : std::to_string(needed) + " to " + std::to_string(columns_.size())) +
                      " (" + joined(columns_) + ")");
}

const std::string& CsvColumns::field(const std::vector<std::string>& row, const std::string& column) const {
  static const std::string kEmpty;
  const int i = indexOf(column);
  return i >= 0 && static_cast<std::size_t>(i) < row.size() ? row[static_cast<std::size_t>(i)] : kEmpty;
}

int CsvColumns::indexOf(const std::string& column) const {
  const auto it = std::find(columns_.begin(), columns_.end(), column);
  return it == columns_.end() ? -1 : static_cast<int>(it - columns_.begin());
}

void forEachCsvRow(const std::string& path,
                   const std::function<void(const std::vector<std::string>&, const std::string&)>& row) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  std::string line;
  for (std::size_t line_no = 1; std::getline(in, line); ++line_no) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    row(splitFields(t), path + ":" + std::to_string(line_no));
  }
  if (in.bad()) throw IOError("cannot read '" + path + "'");
}

double parseFiniteNumber(const std::string& field, const std::string& where, const std::string& column) {
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  if (field.empty() || end != field.c_str() + field.size() || !std::isfinite(v))
    throw FormatError(where + ": column '" + column + "': '" + clipped(field) + "' is not a finite number");
  return v;
}

bool hasQuaternionColumns(const std::vector<std::string>& header, const std::string& where) {
  const auto n = std::count_if(header.begin(), header.end(),
                               [](const std::string& c) { return c == "qx" || c == "qy" || c == "qz" || c == "qw"; });
  if (n != 0 && n != 4) throw FormatError(where + ": an orientation needs all of qx, qy, qz, qw");
  return n == 4;
}

bool parseQuaternion(const CsvColumns& columns, const std::vector<std::string>& row, const std::string& where,
                     double q[4]) {
  static const char* const kNames[4] = {"qx", "qy", "qz", "qw"};
  int given = 0;
  for (const char* c : kNames) given += !columns.field(row, c).empty();
  if (given == 0) return false;
  if (given != 4) throw FormatError(where + ": an orientation needs all of qx, qy, qz, qw");
  for (int i = 0; i < 4; ++i) q[i] = parseFiniteNumber(columns.field(row, kNames[i]), where, kNames[i]);
  return true;
}

}  // namespace io
}  // namespace pcl_hfl
