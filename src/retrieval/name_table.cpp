// SPDX-License-Identifier: BSD-3-Clause
#include "retrieval/name_table.h"

#include <algorithm>
#include <functional>
#include <limits>

#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace retrieval {
namespace detail {

namespace {
constexpr std::size_t kMaxRows = std::numeric_limits<std::uint32_t>::max() - 1;
}

std::size_t NameTable::slotOf(std::string_view name) const {
  // The first slot of the probe sequence that is empty or holds `name`; slots_ is never full.
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t s = std::hash<std::string_view>()(name) & mask;; s = (s + 1) & mask)
    if (slots_[s] == 0 || (*this)[slots_[s] - 1] == name) return s;
}

std::optional<std::size_t> NameTable::find(std::string_view name) const {
  if (slots_.empty()) return std::nullopt;
  const std::uint32_t row = slots_[slotOf(name)];
  if (row == 0) return std::nullopt;
  return row - 1;
}

void NameTable::growSlots(std::size_t rows) {
  if (rows > kMaxRows) throw InvalidInputError("an index holds at most " + std::to_string(kMaxRows) + " descriptors");
  if (rows * 4 <= slots_.size() * 3) return;
  std::size_t capacity = 16;
  while (capacity * 3 < rows * 4) capacity *= 2;
  slots_.assign(capacity, 0);
  for (std::size_t i = 0; i < size(); ++i) insertSlot(i);
}

void NameTable::insertSlot(std::size_t row) { slots_[slotOf((*this)[row])] = static_cast<std::uint32_t>(row + 1); }

void NameTable::popBack() {
  slots_[slotOf((*this)[size() - 1])] = 0;
  chars_.resize(size() > 1 ? ends_[size() - 2] : 0);
  ends_.pop_back();
}

void NameTable::reserve(std::size_t rows, std::size_t chars) {
  growSlots(size() + rows);
  // Geometric, as push_back's growth: callers reserve for every batch, some of one name.
  if (size() + rows > ends_.capacity()) ends_.reserve(std::max(size() + rows, 2 * ends_.capacity()));
  if (chars_.size() + chars > chars_.capacity()) chars_.reserve(std::max(chars_.size() + chars, 2 * chars_.capacity()));
}

void NameTable::push_back(std::string_view name) {
  growSlots(size() + 1);
  const std::size_t slot = slotOf(name);
  if (slots_[slot] != 0) throw InvalidInputError("duplicate descriptor name '" + io::clipped(std::string(name)) + "'");
  chars_.append(name);
  ends_.push_back(chars_.size());
  slots_[slot] = static_cast<std::uint32_t>(size());
}

void NameTable::append(const std::vector<std::string>& names) {
  std::size_t chars = 0;
  for (const auto& n : names) chars += n.size();
  reserve(names.size(), chars);  // no rehash below, so the rows added can be taken back one by one
  const std::size_t before = size();
  try {
    for (const auto& n : names) push_back(n);
  } catch (...) {
    while (size() > before) popBack();
    throw;
  }
}

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
