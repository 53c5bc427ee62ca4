// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Integers read from JSON metadata (.desc, .hfli, verifier parameters): nlohmann's get<int>() casts whatever number
// the file holds, and a float such as 7e40 cast to an integer type is undefined behaviour (found by
// fuzz_descriptor_file); a negative number read as unsigned wraps. jsonInteger accepts only integers in T's range.
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>

#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

/** The integer \p j[\p key] as T. \throws nlohmann::json::exception if \p key is missing, FormatError naming
 *  \p where if the value is not an integer JSON number within T's range. */
template <typename T>
T jsonInteger(const nlohmann::json& j, const char* key, const std::string& where) {
  static_assert(std::is_integral<T>::value && !std::is_same<T, bool>::value, "jsonInteger reads integers");
  const nlohmann::json& v = j.at(key);
  bool in_range = false;
  if (v.is_number_unsigned()) {
    in_range = v.get<std::uint64_t>() <= static_cast<std::uint64_t>(std::numeric_limits<T>::max());
  } else if (v.is_number_integer()) {
    const auto x = v.get<std::int64_t>();  // a negative one: nlohmann stores non-negative integers as unsigned
    in_range = std::is_signed<T>::value && x >= static_cast<std::int64_t>(std::numeric_limits<T>::min());
  }
  if (!in_range)
    throw FormatError(where + ": '" + key + "' is not an integer from " + std::to_string(std::numeric_limits<T>::min()) +
                      " to " + std::to_string(std::numeric_limits<T>::max()));
  return v.is_number_unsigned() ? static_cast<T>(v.get<std::uint64_t>()) : static_cast<T>(v.get<std::int64_t>());
}

}  // namespace io
}  // namespace pcl_hfl
