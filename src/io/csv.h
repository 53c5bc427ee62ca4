// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one reading of the small CSV files (positions, dataset manifests): fields split at commas and trimmed, blank
// and '#' lines skipped, an optional header naming the columns in any order, finite numbers, and errors that name
// "file:line" and clip the offending text. Both readers apply the same rules through it.
#include <functional>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace io {

/** The columns of a CSV file: \p positional in that order unless a header line names them. */
class CsvColumns {
 public:
  CsvColumns(std::vector<std::string> known, std::vector<std::string> positional, std::vector<std::string> required);

  /** Takes the order of a header line. \throws FormatError naming \p where for unknown, repeated or missing
   *  required columns. */
  void setHeader(const std::vector<std::string>& fields, const std::string& where);
  /** \throws FormatError unless \p row has a field for every required column and none beyond the last column. */
  void checkRow(const std::vector<std::string>& row, const std::string& where) const;
  /** The field of \p column in \p row; empty when the file has no such column or the row ends before it. */
  const std::string& field(const std::vector<std::string>& row, const std::string& column) const;

 private:
  int indexOf(const std::string& column) const;

  std::vector<std::string> known_, columns_, required_;
};

/** Calls \p row for every line of \p path that is neither blank nor a '#' comment, with its trimmed fields and
 *  "path:line". \throws IOError when the file cannot be read. */
void forEachCsvRow(const std::string& path,
                   const std::function<void(const std::vector<std::string>& fields, const std::string& where)>& row);

/** Whether a header names the orientation columns: all of qx, qy, qz, qw or none. \throws FormatError naming
 *  \p where for some of them only. */
bool hasQuaternionColumns(const std::vector<std::string>& header, const std::string& where);

/** Reads qx, qy, qz, qw of \p row into \p q (x, y, z, w): false when all four are empty (no orientation).
 *  \throws FormatError for some empty, or one that is not a finite number. */
bool parseQuaternion(const CsvColumns& columns, const std::vector<std::string>& row, const std::string& where,
                     double q[4]);

/** \p field as a finite number. \throws FormatError "<where>: column '<column>': '<field>' is not a finite number". */
double parseFiniteNumber(const std::string& field, const std::string& where, const std::string& column);

}  // namespace io
}  // namespace pcl_hfl
