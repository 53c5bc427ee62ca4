// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file descriptor_index.h A searchable, growable, saveable database of named global descriptors.
 *  Modes and file format: docs/retrieval.md. */
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/index_params.h>
#include <pcl_hfl/retrieval/positions.h>

namespace pcl_hfl {
namespace retrieval {

/** One result: row id in the index and Euclidean (not squared) L2 distance. */
struct Match {
  std::size_t id = 0;  ///< row in the index (the scan id of a PlaceRecognizer)
  float distance = 0.0f;
};

/** Descriptors (float32, row-major), their names, optional positions, and the search structures of the chosen mode.
 *  Approximate structures are built lazily on the first search after a change; search() is safe to call from
 *  several threads once built (call buildSearchStructure() to build up front). */
class DescriptorIndex {
 public:
  using Ptr = std::shared_ptr<DescriptorIndex>;
  using ConstPtr = std::shared_ptr<const DescriptorIndex>;

  /** An empty index that takes its dimension and model from the first add(). */
  DescriptorIndex();
  DescriptorIndex(int descriptor_size, const io::ModelIdentity& model);
  ~DescriptorIndex();
  DescriptorIndex(DescriptorIndex&&) noexcept;
  DescriptorIndex& operator=(DescriptorIndex&&) noexcept;

  void setParams(const IndexParams& params);
  const IndexParams& getParams() const;

  /** Appends `set` (a map that grows). \throws InvalidInputError on a model/dimension mismatch or a name already
   *  in the index; nothing is added then. */
  void add(const io::DescriptorSet& set);
  /** Appends every row of `other` with its name and position, after the rows already here (merging the indexes of
   *  shards of one map, in shard order, gives the index of the whole map). The search structure is rebuilt or
   *  extended as after add(set). \throws InvalidInputError as add(set). */
  void add(const DescriptorIndex& other);

  std::size_t size() const;
  int getDescriptorSize() const;
  const io::ModelIdentity& getModel() const;
  /** \throws InvalidInputError when i >= size(). */
  std::string getName(std::size_t i) const;
  const float* getDescriptor(std::size_t i) const;
  /** Row of `name`, or nullopt. */
  std::optional<std::size_t> find(const std::string& name) const;

  void setPosition(std::size_t i, const Position& p);
  std::optional<Position> getPosition(std::size_t i) const;
  /** Attaches the position of every record whose name is in the index; returns how many matched. */
  std::size_t attachPositions(const std::vector<PositionRecord>& records);

  /** Builds the structures of the current mode now (otherwise the first search does). */
  void buildSearchStructure() const;
  /** One line on the built structure of the mode (e.g. the FAISS index, its lists and code size); empty for exact. */
  std::string describeSearchStructure() const;

  /** The k nearest rows of one query (`getDescriptorSize()` floats), closest first. Fewer when the index is smaller. */
  std::vector<Match> search(const float* query, int k) const;
  /** Batched: `num_queries` row-major queries. Exact mode runs one blocked GEMM per block of queries. */
  std::vector<std::vector<Match>> search(const float* queries, std::size_t num_queries, int k) const;
  /** Exact search whatever the mode (ground truth for the approximate modes). */
  std::vector<std::vector<Match>> searchExact(const float* queries, std::size_t num_queries, int k) const;

  /** Heap bytes held for the descriptors, norms, names and the current mode's structures (FLANN trees estimated).
   *  The rows of a loaded index are not counted: they stay in the file's read-only mapping (page cache). */
  std::size_t memoryBytes() const;

  /** Atomic save in the .hfli format: descriptors, names, positions, model, params and, in kdtree/kmeans mode, the
   *  FLANN structure (built now if needed), so every load searches the same trees without rebuilding them; int8
   *  codes are re-encoded on load. \throws IOError. */
  void save(const std::string& path) const;
  /** Maps the file read-only and keeps the float32 rows there: exact/FLANN modes read them from the page cache,
   *  int8 mode encodes them once and then touches only re-ranked rows, so RAM holds codes, norms and names
   *  (about 0.5 KiB per descriptor). add() copies the rows to the heap first. Replacing the file by rename (as
   *  save() does) is safe while it is mapped; truncating it in place is not.
   *  \throws IOError, FormatError (truncated, corrupt, foreign, unsupported version) naming the file. */
  static DescriptorIndex load(const std::string& path);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace retrieval
}  // namespace pcl_hfl
