// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What every reader does at the library boundary: only pcl_hfl's typed errors leave it (a FormatError naming the
// source for anything foreign: FLANN, nlohmann, the standard library), and input echoed into a message is clipped,
// so a message stays one short line (docs/reliability.md).
#include <new>
#include <string>
#include <utility>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

/** \p text for an error message: at most \p max bytes (then "..."), control characters as '?'. */
inline std::string clipped(const std::string& text, std::size_t max = 40) {
  std::string out = text.size() > max ? text.substr(0, max) + "..." : text;
  for (char& c : out)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  return out;
}

/** Runs \p read; rethrows pcl_hfl errors as they are and turns every other exception into a FormatError naming
 *  \p source (a huge allocation is a size field the file lies about: the readers bound claims by the file size). */
template <typename Read>
auto guardReader(const std::string& source, Read&& read) -> decltype(read()) {
  try {
    return std::forward<Read>(read)();
  } catch (const Exception&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw FormatError(source + ": not enough memory for what the file claims to hold");
  } catch (const std::exception& e) {
    throw FormatError(source + ": unreadable (" + clipped(e.what(), 120) + ")");
  }
}

}  // namespace io
}  // namespace pcl_hfl
