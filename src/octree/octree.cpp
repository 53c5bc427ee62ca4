// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/octree/octree.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {

namespace {

constexpr int kBatchShift = 48;
constexpr std::uint64_t kKeyMask = (std::uint64_t(1) << kBatchShift) - 1;

/** Spread the low 21 bits of v so bit k lands at bit 3k. */
std::uint64_t spreadBits3(std::uint64_t v) {
  v &= 0x1fffffULL;
  v = (v | (v << 32)) & 0x1f00000000ffffULL;
  v = (v | (v << 16)) & 0x1f0000ff0000ffULL;
  v = (v | (v << 8)) & 0x100f00f00f00f00fULL;
  v = (v | (v << 4)) & 0x10c30c30c30c30c3ULL;
  v = (v | (v << 2)) & 0x1249249249249249ULL;
  return v;
}

/** Inverse of spreadBits3: gather bits 0, 3, 6, ... */
std::uint32_t compactBits3(std::uint64_t v) {
  v &= 0x1249249249249249ULL;
  v = (v ^ (v >> 2)) & 0x10c30c30c30c30c3ULL;
  v = (v ^ (v >> 4)) & 0x100f00f00f00f00fULL;
  v = (v ^ (v >> 8)) & 0x1f0000ff0000ffULL;
  v = (v ^ (v >> 16)) & 0x1f00000000ffffULL;
  v = (v ^ (v >> 32)) & 0x1fffffULL;
  return static_cast<std::uint32_t>(v);
}

/** x is the most significant bit of each triple (ocnn's shuffled key). */
std::uint64_t mortonKey(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return (spreadBits3(x) << 2) | (spreadBits3(y) << 1) | spreadBits3(z);
}

struct KeyIndex {
  std::uint64_t key;
  std::uint32_t index;
};

/** Stable LSD radix sort on the low `bits` bits of the key: keeps file order inside a leaf, which fixes the
 *  summation order of the leaf averages to the official one (sequential scatter_add in point order). */
void radixSortByKey(std::vector<KeyIndex>& items, int bits) {
  constexpr int kDigit = 11;
  constexpr std::size_t kBuckets = std::size_t(1) << kDigit;
  // Scratch kept per thread: page faults on fresh buffers cost more than the sort itself on small VMs.
  thread_local std::vector<KeyIndex> tmp;
  thread_local std::vector<std::size_t> count(kBuckets);
  tmp.resize(items.size());
  for (int shift = 0; shift < bits; shift += kDigit) {
    std::fill(count.begin(), count.end(), 0);
    for (const auto& it : items) ++count[(it.key >> shift) & (kBuckets - 1)];
    std::size_t sum = 0;
    for (auto& c : count) {
      const std::size_t c0 = c;
      c = sum;
      sum += c0;
    }
    for (const auto& it : items) tmp[count[(it.key >> shift) & (kBuckets - 1)]++] = it;
    items.swap(tmp);
  }
}

/** For child slot c and neighbour slot k: which neighbour of the parent holds that neighbour, and in which child
 *  slot. Encoded as parent_slot * 8 + child_slot. */
std::array<std::array<int, 27>, 8> makeNeighbourLut() {
  std::array<std::array<int, 27>, 8> lut{};
  for (int c = 0; c < 8; ++c) {
    const int b[3] = {(c >> 2) & 1, (c >> 1) & 1, c & 1};
    for (int k = 0; k < 27; ++k) {
      const int d[3] = {k / 9 - 1, (k / 3) % 3 - 1, k % 3 - 1};
      int parent_slot = 0, child_slot = 0;
      for (int a = 0; a < 3; ++a) {
        const int t = b[a] + d[a];           // in {-1, 0, 1, 2}
        const int p = t < 0 ? -1 : t / 2;    // parent offset
        parent_slot = parent_slot * 3 + (p + 1);
        child_slot = child_slot * 2 + (t & 1);
      }
      lut[c][k] = parent_slot * 8 + child_slot;
    }
  }
  return lut;
}

}  // namespace

Octree::Octree(int depth) : depth_(depth) {
  if (depth < kMinDepth || depth > kMaxDepth)
    throw InvalidInputError("octree depth " + std::to_string(depth) + " is outside the supported range [" +
                            std::to_string(kMinDepth) + ", " + std::to_string(kMaxDepth) + "]");
}

std::vector<std::int32_t> Octree::pointRows(const PointMatrix& cloud, int depth, int batch_index) const {
  if (depth < 0 || depth > depth_) throw InvalidInputError("pointRows: depth " + std::to_string(depth) + " out of range");
  if (batch_index < 0 || batch_index >= batch_size_)
    throw InvalidInputError("pointRows: cloud " + std::to_string(batch_index) + " is not in the batch");
  const OctreeLevel& lv = getLevel(depth);
  const std::uint64_t coord_mask = (std::uint64_t(1) << depth_) - 1;
  const float scale = std::ldexp(1.0f, depth_ - 1);
  const std::uint64_t batch_bits = static_cast<std::uint64_t>(batch_index) << kBatchShift;
  std::vector<std::int32_t> rows(static_cast<std::size_t>(cloud.rows()));
  for (Eigen::Index i = 0; i < cloud.rows(); ++i) {
    std::uint32_t c[3];
    for (int a = 0; a < 3; ++a)  // the leaf coordinates exactly as build() computes them, then the ancestor's
      c[a] = static_cast<std::uint32_t>((static_cast<std::int64_t>((cloud(i, a) + 1.0f) * scale) & coord_mask) >>
                                        (depth_ - depth));
    const std::uint64_t key = batch_bits | mortonKey(c[0], c[1], c[2]);
    const auto it = std::lower_bound(lv.keys.begin(), lv.keys.end(), key);
    if (it == lv.keys.end() || *it != key)
      throw InvalidInputError("pointRows: point " + std::to_string(i) + " lies in no octant of the built octree");
    rows[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(it - lv.keys.begin());
  }
  return rows;
}

const OctreeLevel& Octree::getLevel(int d) const {
  if (d < 0 || d >= static_cast<int>(levels_.size()))
    throw InvalidInputError("octree depth " + std::to_string(d) + " is not built (tree depth " +
                            std::to_string(depth_) + ")");
  return levels_[static_cast<std::size_t>(d)];
}

void Octree::build(const std::vector<PointMatrix>& clouds) {
  if (clouds.empty()) throw InvalidInputError("cannot build an octree of an empty batch");
  if (clouds.size() >= (std::size_t(1) << 15)) throw InvalidInputError("batch too large for 48-bit keys");
  const int D = depth_;
  const std::uint64_t coord_mask = (std::uint64_t(1) << D) - 1;
  const float scale = std::ldexp(1.0f, D - 1);

  batch_size_ = static_cast<int>(clouds.size());
  // Rebuilding reuses the previous allocations (clear keeps capacity).
  levels_.resize(static_cast<std::size_t>(D + 1));
  for (int d = 0; d <= D; ++d) {
    OctreeLevel& lv = levels_[static_cast<std::size_t>(d)];
    lv.depth = d;
    for (auto* v : {&lv.xyz, &lv.batch_id, &lv.parent, &lv.children, &lv.neighbours}) v->clear();
    lv.keys.clear();
    lv.batch_count.assign(clouds.size(), 0);
  }
  feature_p_.clear();

  OctreeLevel& leaf = levels_[static_cast<std::size_t>(D)];
  thread_local std::vector<KeyIndex> items;
  for (std::size_t b = 0; b < clouds.size(); ++b) {
    const PointMatrix& pts = clouds[b];
    const Eigen::Index n = pts.rows();
    if (n == 0) throw InvalidInputError("cloud " + std::to_string(b) + " of the batch is empty");
    if (n >= (Eigen::Index(1) << 32)) throw InvalidInputError("cloud too large");
    items.resize(static_cast<std::size_t>(n));
    bool inside = true;
    for (Eigen::Index i = 0; i < n; ++i) {
      std::uint32_t c[3];
      for (int a = 0; a < 3; ++a) {
        const float v = pts(i, a);
        inside = inside && v >= -1.0f && v <= 1.0f;
        // trunc((p + 1) * 2^(D-1)) masked to D bits: +1.0 wraps to octant 0, as in ocnn.
        c[a] = static_cast<std::uint32_t>(static_cast<std::int64_t>((v + 1.0f) * scale) & coord_mask);
      }
      items[static_cast<std::size_t>(i)] = {mortonKey(c[0], c[1], c[2]), static_cast<std::uint32_t>(i)};
    }
    if (!inside)
      throw InvalidInputError("cloud " + std::to_string(b) +
                              " has points outside [-1,1]^3 (or not finite): preprocess the cloud first");
    radixSortByKey(items, 3 * D);

    const std::uint64_t batch_bits = static_cast<std::uint64_t>(b) << kBatchShift;
    std::size_t first = 0;
    while (first < items.size()) {
      const std::uint64_t key = items[first].key;
      float sum[3] = {0.f, 0.f, 0.f};
      std::size_t last = first;
      for (; last < items.size() && items[last].key == key; ++last)
        for (int a = 0; a < 3; ++a) sum[a] += (pts(items[last].index, a) + 1.0f) * scale;
      const float count = static_cast<float>(last - first);
      const float inv = std::ldexp(1.0f, 1 - D);
      for (int a = 0; a < 3; ++a) feature_p_.push_back(sum[a] / count * inv - 1.0f);
      leaf.keys.push_back(batch_bits | key);
      ++leaf.batch_count[b];
      first = last;
    }
  }

  // Coarser depths: unique(parent keys), which stay sorted because the batch bits sit above the key bits.
  // Depths below kFullDepth are dense grids, as in ocnn (every octant there counts as non-empty).
  for (int d = D; d >= 1; --d) {
    OctreeLevel& child = levels_[static_cast<std::size_t>(d)];
    OctreeLevel& parent = levels_[static_cast<std::size_t>(d - 1)];
    const bool dense = d - 1 < kFullDepth;
    const std::uint64_t dense_count = std::uint64_t(1) << (3 * (d - 1));
    if (dense) {
      for (std::size_t b = 0; b < clouds.size(); ++b) {
        for (std::uint64_t k = 0; k < dense_count; ++k) parent.keys.push_back((std::uint64_t(b) << kBatchShift) | k);
        parent.batch_count[b] = static_cast<std::int32_t>(dense_count);
      }
      parent.children.assign(8 * parent.keys.size(), -1);
    }
    child.parent.resize(child.size());
    for (std::size_t i = 0; i < child.size(); ++i) {
      const std::uint64_t k = child.keys[i];
      const std::uint64_t pk = (k & ~kKeyMask) | ((k & kKeyMask) >> 3);
      if (dense) {
        child.parent[i] = static_cast<std::int32_t>((k >> kBatchShift) * dense_count + ((k & kKeyMask) >> 3));
      } else {
        if (parent.keys.empty() || parent.keys.back() != pk) {
          parent.keys.push_back(pk);
          parent.children.insert(parent.children.end(), 8, -1);
          ++parent.batch_count[static_cast<std::size_t>(k >> kBatchShift)];
        }
        child.parent[i] = static_cast<std::int32_t>(parent.keys.size() - 1);
      }
      parent.children[8 * static_cast<std::size_t>(child.parent[i]) + (k & 7)] = static_cast<std::int32_t>(i);
    }
  }

  // Coordinates, batch ids, and the 3x3x3 neighbour tables top-down from the roots.
  static const auto lut = makeNeighbourLut();
  for (int d = 0; d <= D; ++d) {
    OctreeLevel& lv = levels_[static_cast<std::size_t>(d)];
    const std::size_t n = lv.size();
    lv.xyz.resize(3 * n);
    lv.batch_id.resize(n);
    lv.neighbours.assign(27 * n, -1);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint64_t k = lv.keys[i] & kKeyMask;
      lv.batch_id[i] = static_cast<std::int32_t>(lv.keys[i] >> kBatchShift);
      lv.xyz[3 * i + 0] = static_cast<std::int32_t>(compactBits3(k >> 2));
      lv.xyz[3 * i + 1] = static_cast<std::int32_t>(compactBits3(k >> 1));
      lv.xyz[3 * i + 2] = static_cast<std::int32_t>(compactBits3(k));
    }
    if (d == 0) {
      for (std::size_t i = 0; i < n; ++i) lv.neighbours[27 * i + 13] = static_cast<std::int32_t>(i);
      continue;
    }
    const OctreeLevel& up = levels_[static_cast<std::size_t>(d - 1)];
    const std::int32_t* up_children = up.children.data();
    const std::int32_t* up_neighbours = up.neighbours.data();
    for (std::size_t i = 0; i < n; ++i) {
      const auto& row = lut[lv.keys[i] & 7];
      const std::int32_t* pn = up_neighbours + 27 * static_cast<std::size_t>(lv.parent[i]);
      std::int32_t* out = lv.neighbours.data() + 27 * i;
      for (int k = 0; k < 27; ++k) {
        const int code = row[k];
        const std::int32_t q = pn[code >> 3];
        out[k] = q < 0 ? -1 : up_children[8 * static_cast<std::size_t>(q) + (code & 7)];
      }
    }
  }
}

}  // namespace pcl_hfl
