// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/retrieval/positions.h>

#include <unordered_set>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/descriptor_file.h>

#include "io/csv.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace retrieval {

std::vector<PositionRecord> readPositionsCsv(const std::string& path) {
  return io::guardReader(path, [&] {
    // name,x,y[,z] without a header; a header starting with "name" may order and add columns.
    io::CsvColumns columns({"name", "x", "y", "z", "run", "time", "location"}, {"name", "x", "y", "z"},
                           {"name", "x", "y"});
    bool first = true;
    std::vector<PositionRecord> records;
    std::unordered_set<std::string> seen;
    io::forEachCsvRow(path, [&](const std::vector<std::string>& f, const std::string& where) {
      const bool header = first && f[0] == "name";
      first = false;
      if (header) return columns.setHeader(f, where);
      columns.checkRow(f, where);
      PositionRecord r;
      r.name = columns.field(f, "name");
      try {  // the names of descriptor files
        io::validateDescriptorName(r.name);
      } catch (const InvalidInputError& e) {
        throw FormatError(where + ": " + e.what());
      }
      r.position.x = io::parseFiniteNumber(columns.field(f, "x"), where, "x");
      r.position.y = io::parseFiniteNumber(columns.field(f, "y"), where, "y");
      if (!columns.field(f, "z").empty()) {
        r.position.z = io::parseFiniteNumber(columns.field(f, "z"), where, "z");
        r.position.has_z = true;
      }
      r.run = columns.field(f, "run");
      if (!columns.field(f, "time").empty()) r.time = io::parseFiniteNumber(columns.field(f, "time"), where, "time");
      r.location = columns.field(f, "location");
      if (!seen.insert(r.name).second) throw FormatError(where + ": duplicate name '" + io::clipped(r.name) + "'");
      records.push_back(std::move(r));
    });
    return records;
  });
}

}  // namespace retrieval
}  // namespace pcl_hfl
