// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Compressed search: every row stored as int8 codes with one scale (x ~ scale * code); the query is quantised to
// int16, so the scan is integer multiply-adds over 1 byte per dimension (memory-bound), then a shortlist is
// re-ranked with exact float32 distances.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "retrieval/top_k.h"

namespace pcl_hfl {
namespace retrieval {
namespace detail {

class Int8Codes {
 public:
  explicit Int8Codes(int dim = 0) : dim_(dim) {}
  /** Quantises rows [size(), n) of `rows`, so growing maps only encode what is new. */
  void extend(const float* rows, std::size_t n);
  void clear() { codes_.clear(); scales_.clear(); }
  std::size_t size() const { return scales_.size(); }
  std::size_t memoryBytes() const { return codes_.size() + scales_.size() * sizeof(float); }

  /** The `shortlist` rows with the smallest approximate squared distance to `query` (`row_norms` are the exact
   *  squared norms), unordered. Parallel over row ranges (OpenMP). */
  std::vector<Candidate> scan(const float* query, const float* row_norms, std::size_t shortlist) const;

 private:
  int dim_;
  std::vector<std::int8_t> codes_;
  std::vector<float> scales_;
};

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
