// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Bounded selection of the k smallest (distance, index) pairs; ties broken by the smaller index.
#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

struct Candidate {
  float dist;  // squared distance
  std::size_t index;
  bool operator<(const Candidate& o) const { return dist < o.dist || (dist == o.dist && index < o.index); }
};

class TopK {
 public:
  explicit TopK(std::size_t k) : k_(k) { heap_.reserve(k + 1); }
  /** Admission threshold: anything not below it cannot enter. */
  float worst() const { return heap_.size() < k_ ? std::numeric_limits<float>::infinity() : heap_.front().dist; }
  void push(float dist, std::size_t index) {
    const Candidate c{dist, index};
    if (heap_.size() < k_) {
      heap_.push_back(c);
      std::push_heap(heap_.begin(), heap_.end());
    } else if (k_ > 0 && c < heap_.front()) {
      std::pop_heap(heap_.begin(), heap_.end());
      heap_.back() = c;
      std::push_heap(heap_.begin(), heap_.end());
    }
  }
  void merge(const TopK& other) {
    for (const auto& c : other.heap_) push(c.dist, c.index);
  }
  /** Ascending; empties the selection. */
  std::vector<Candidate> take() {
    std::sort_heap(heap_.begin(), heap_.end());
    return std::move(heap_);
  }

 private:
  std::size_t k_;
  std::vector<Candidate> heap_;  // max-heap on (dist, index)
};

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
