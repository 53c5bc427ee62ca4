// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file name_table.h The names of an index's rows in one character buffer with an open-addressing hash of row
 *  numbers: ~(name length + 14) bytes per row, where a vector of strings plus a map from name to row took ~160 bytes
 *  for the 20-character names of a large map (the larger part of a faiss index's memory at 10M rows). */
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

class NameTable {
 public:
  std::size_t size() const { return ends_.size(); }
  bool empty() const { return ends_.empty(); }

  /** Name of row \p i (i < size()); valid until the next append. */
  std::string_view operator[](std::size_t i) const {
    const std::uint64_t begin = i == 0 ? 0 : ends_[i - 1];
    return std::string_view(chars_).substr(begin, ends_[i] - begin);
  }

  std::optional<std::size_t> find(std::string_view name) const;

  /** Appends the names as rows size().. in order. \throws InvalidInputError on a name the table holds or one given
   *  twice, leaving the table as it was. */
  void append(const std::vector<std::string>& names);

  /** Appends one name. \throws InvalidInputError on a name the table holds (the table is unchanged). */
  void push_back(std::string_view name);

  /** Room for \p rows more rows of \p chars characters in all, so appending them does not reallocate. */
  void reserve(std::size_t rows, std::size_t chars);

  std::size_t memoryBytes() const {
    return chars_.capacity() + ends_.capacity() * sizeof(ends_[0]) + slots_.capacity() * sizeof(slots_[0]);
  }

 private:
  // Slots hold row + 1 (0 = empty), at most three quarters full; linear probing. Rows past 2^32 - 2 are refused.
  std::size_t slotOf(std::string_view name) const;
  void growSlots(std::size_t rows);
  void insertSlot(std::size_t row);
  void popBack();  // removes the last row (its slot is the last inserted, so probing stays valid)

  std::string chars_;
  std::vector<std::uint64_t> ends_;  // row i is chars_[ends_[i - 1], ends_[i])
  std::vector<std::uint32_t> slots_;
};

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
