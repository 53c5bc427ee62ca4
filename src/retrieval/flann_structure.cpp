// SPDX-License-Identifier: BSD-3-Clause
#include "retrieval/flann_structure.h"

#include <cassert>
#include <cstdint>
#include <cstring>
#include <vector>

#include <flann/general.h>
#include <flann/util/serialization.h>
#include <lz4.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

namespace {

// FLANN 1.9's LoadArchive (flann/util/serialization.h): an uncompressed header, then LZ4 blocks of at most
// BLOCK_BYTES decoded bytes, each compressed with the previous one as dictionary (two alternating buffers), a block
// size before every block but the first, a zero size at the end. A value never straddles two blocks: reading one
// that does not fit the rest of a block moves to the next block.
constexpr std::size_t kBlockBytes = BLOCK_BYTES;
// FLANN reads trees recursively; deeper trees than any build produces would exhaust the stack.
constexpr std::size_t kMaxTreeDepth = 2000;

class FlannStream {
 public:
  FlannStream(const char* data, std::size_t size, const std::string& path)
      : data_(data), size_(size), path_(path), blocks_(2 * kBlockBytes) {
    const std::size_t head_size = sizeof(flann::IndexHeaderStruct);
    std::memcpy(&header_, raw(head_size, "header"), head_size);
    // FLANN reads a "v1.0" signature another way; this build writes v1.1 only.
    if (std::strncmp(header_.signature, "FLANN_INDEX_v1.1", sizeof(header_.signature)) != 0)
      fail("not a FLANN 1.9 structure (signature)");
    LZ4_setStreamDecode(&lz4_, nullptr, 0);
    buffer_ = blocks_.data();
    std::memcpy(buffer_, &header_, head_size);
    block_size_ = decode(buffer_ + head_size, header_.first_block_size) + head_size;
    if (block_size_ > kBlockBytes) fail("first block too large");
  }

  const flann::IndexHeaderStruct& header() const { return header_; }

  template <typename T>
  T get(const char* what) {
    T value;
    std::memcpy(&value, take(sizeof(T), what), sizeof(T));
    return value;
  }
  bool getBool(const char* what) {
    const auto byte = get<std::uint8_t>(what);
    if (byte > 1) fail(std::string(what) + " is not a boolean");
    return byte == 1;
  }
  /** FLANN's load_binary: whole blocks first, then the rest. */
  void skipBinary(std::size_t n, const char* what) {
    for (; n > kBlockBytes; n -= kBlockBytes) take(kBlockBytes, what);
    take(n, what);
  }
  /** The zero block size FLANN's loader reads when it ends, and nothing after it. */
  void finish() {
    if (rawSize("end marker") != 0) fail("data after the end of the structure");
    if (pos_ != size_) fail(std::to_string(size_ - pos_) + " bytes after the end marker");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw FormatError(path_ + ": corrupt search structure (" + why + ")");
  }

 private:
  const char* raw(std::size_t n, const char* what) {
    if (n > size_ - pos_) fail(std::string("ends inside the ") + what);
    const char* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  std::size_t rawSize(const char* what) {
    std::size_t v;
    std::memcpy(&v, raw(sizeof(v), what), sizeof(v));
    return v;
  }
  std::size_t decode(char* out, std::size_t compressed) {
    if (compressed == 0 || compressed >= static_cast<std::size_t>(LZ4_COMPRESSBOUND(kBlockBytes)))
      fail("block size " + std::to_string(compressed));
    const char* in = raw(compressed, "compressed block");
    const int n = LZ4_decompress_safe_continue(&lz4_, in, out, static_cast<int>(compressed), static_cast<int>(kBlockBytes));
    if (n <= 0) fail("a block does not decompress");
    return static_cast<std::size_t>(n);
  }
  const char* take(std::size_t n, const char* what) {
    if (ptr_ + n > block_size_) {  // FLANN's preparePtr: on to the other buffer and the next block
      buffer_ = buffer_ == blocks_.data() ? blocks_.data() + kBlockBytes : blocks_.data();
      block_size_ = decode(buffer_, rawSize(what));
      ptr_ = 0;
      if (n > block_size_) fail(std::string("the ") + what + " does not fit its block");
    }
    const char* p = buffer_ + ptr_;
    ptr_ += n;
    return p;
  }

  const char* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  const std::string& path_;
  flann::IndexHeaderStruct header_;
  std::vector<char> blocks_;
  char* buffer_ = nullptr;
  std::size_t block_size_ = 0, ptr_ = 0;
  LZ4_streamDecode_t lz4_;
};

/** NNIndex<Distance>::serialize, for an index over \p rows given rows (no stored dataset, no removed points). */
void checkBase(FlannStream& s, std::size_t rows, std::size_t dim) {
  s.skipBinary(sizeof(flann::IndexHeaderStruct), "header");
  if (s.get<std::size_t>("size") != rows) s.fail("its row count differs from the index's");
  if (s.get<std::size_t>("dimension") != dim) s.fail("its dimension differs from the index's");
  s.get<std::size_t>("size at build");
  if (s.getBool("dataset flag")) s.fail("holds a copy of the rows");
  s.get<std::size_t>("last id");
  const auto ids = s.get<std::size_t>("id count");
  for (std::size_t i = 0; i < ids; ++i) s.get<std::size_t>("id");
  if (s.getBool("removed flag")) s.fail("has removed points");
  s.get<std::size_t>("removed count");
}

void checkKdTrees(FlannStream& s, const IndexParams& params, std::size_t rows, std::size_t dim) {
  const auto trees = s.get<int>("tree count");
  if (trees != params.kdtree_trees)
    s.fail(std::to_string(trees) + " trees, the index parameters say " + std::to_string(params.kdtree_trees));
  for (int t = 0; t < trees; ++t) {
    std::vector<std::size_t> pending{1};  // the depth of each node still to read, depth first as FLANN reads them
    while (!pending.empty()) {
      const std::size_t depth = pending.back();
      pending.pop_back();
      if (depth > kMaxTreeDepth) s.fail("tree deeper than " + std::to_string(kMaxTreeDepth));
      const auto feature = s.get<int>("node");
      s.get<float>("node");
      const bool leaf = s.getBool("leaf flag");
      // A leaf names its row, an inner node the dimension it splits.
      if (feature < 0 || static_cast<std::size_t>(feature) >= (leaf ? rows : dim))
        s.fail(std::string(leaf ? "leaf row " : "split dimension ") + std::to_string(feature) + " out of range");
      if (!leaf) pending.insert(pending.end(), 2, depth + 1);
    }
  }
}

void checkKMeansTree(FlannStream& s, const IndexParams& params, std::size_t rows, std::size_t dim) {
  const auto branching = s.get<int>("branching");
  if (branching != params.kmeans_branching)
    s.fail("branching " + std::to_string(branching) + ", the index parameters say " +
           std::to_string(params.kmeans_branching));
  s.get<int>("iterations");
  s.get<int>("memory counter");
  s.get<float>("cb index");
  const auto init = s.get<int>("centre initialisation");
  if (init < flann::FLANN_CENTERS_RANDOM || init > flann::FLANN_CENTERS_GROUPWISE) s.fail("unknown centre initialisation");
  std::vector<std::size_t> pending{1};
  while (!pending.empty()) {
    const std::size_t depth = pending.back();
    pending.pop_back();
    if (depth > kMaxTreeDepth) s.fail("tree deeper than " + std::to_string(kMaxTreeDepth));
    s.skipBinary(dim * sizeof(float), "cluster centre");
    s.get<float>("cluster radius");
    s.get<float>("cluster variance");
    const auto cluster_size = s.get<int>("cluster size");
    if (cluster_size < 0) s.fail("negative cluster size");
    const auto children = s.get<std::size_t>("child count");
    if (children == 0) {
      const auto points = s.get<std::size_t>("point count");
      // A leaf's search loops over `cluster size` entries of its point list (found by fuzz_index: a larger size
      // read past the list).
      if (static_cast<std::size_t>(cluster_size) != points)
        s.fail("a leaf of " + std::to_string(points) + " points claims " + std::to_string(cluster_size));
      for (std::size_t i = 0; i < points; ++i)
        if (s.get<std::size_t>("point") >= rows) s.fail("cluster point out of range");
    } else if (children == static_cast<std::size_t>(branching)) {  // FLANN's search visits `branching` children
      pending.insert(pending.end(), children, depth + 1);
    } else {
      s.fail(std::to_string(children) + " children in a tree of branching " + std::to_string(branching));
    }
  }
}

/** The value of an enum field copied from a file, as its integer: loading an enum that holds none of its values is
 *  undefined behaviour (found by fuzz_index, UBSan). */
template <typename E>
std::int32_t rawEnum(const E& field) {
  static_assert(sizeof(E) == sizeof(std::int32_t), "FLANN's header enums are 32-bit");
  std::int32_t v;
  std::memcpy(&v, &field, sizeof(v));
  return v;
}

}  // namespace

void checkFlannStructure(const char* data, std::size_t size, const IndexParams& params, std::size_t rows,
                         std::size_t dim, const std::string& path) {
  FlannStream s(data, size, path);
  const bool kdtree = params.mode == SearchMode::kKdTree;
  const auto& h = s.header();
  if (rawEnum(h.data_type) != flann::FLANN_FLOAT32) s.fail("not over float32 rows");
  if (rawEnum(h.index_type) != (kdtree ? flann::FLANN_INDEX_KDTREE : flann::FLANN_INDEX_KMEANS))
    s.fail(std::string("not a ") + toString(params.mode) + " structure");
  if (h.rows != rows || h.cols != dim) s.fail("its shape differs from the index's");
  checkBase(s, rows, dim);
  if (kdtree) checkKdTrees(s, params, rows, dim);
  else checkKMeansTree(s, params, rows, dim);
  s.finish();
}

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
