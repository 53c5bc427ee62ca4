#pragma once
/** \file descriptor_index.h A searchable, growable, saveable database of named global descriptors.
 *  Modes and file format: docs/retrieval.md. */
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/positions.h>

namespace pcl_hfl {
namespace retrieval {

/** How search() finds neighbours. */
enum class SearchMode {
  kExact,   ///< exact L2 over float32, blocked GEMM (BLAS); what the official evaluation's flat index computes
  kKdTree,  ///< FLANN randomised kd-trees (approximate)
  kKMeans,  ///< FLANN hierarchical k-means tree (approximate)
  kInt8,    ///< int8 scan of all descriptors, then exact float32 re-ranking of a shortlist
};

/** "exact", "kdtree", "kmeans", "int8". */
const char* toString(SearchMode mode);
/** \throws InvalidInputError for an unknown name. */
SearchMode parseSearchMode(const std::string& name);

/** Search parameters. Defaults are documented in docs/retrieval.md and set here. */
struct IndexParams {
  SearchMode mode = SearchMode::kExact;
  int kdtree_trees = 8;       ///< kdtree: number of randomised trees
  int kmeans_branching = 32;  ///< kmeans: branching factor of the tree
  int kmeans_iterations = 11; ///< kmeans: k-means iterations per level
  int checks = 256;           ///< kdtree/kmeans: leaves checked per query (more = slower, more accurate)
  int rerank = 128;           ///< int8: shortlist size re-ranked with exact distances (at least k is used)
  unsigned seed = 42;         ///< seeds FLANN before each build: kmeans trees repeat, kdtree trees do not (FLANN
                              ///< shuffles them from std::random_device); save() stores the built structure
};

/** One result: row in the index and Euclidean (not squared) L2 distance. */
struct Match {
  std::size_t index = 0;
  float distance = 0.0f;
};

/** Descriptors (float32, row-major), their names, optional positions, and the search structures of the chosen mode.
 *  Approximate structures are built lazily on the first search after a change; search() is safe to call from
 *  several threads once built (call prepare() to build up front). */
class DescriptorIndex {
 public:
  using Ptr = std::shared_ptr<DescriptorIndex>;
  using ConstPtr = std::shared_ptr<const DescriptorIndex>;

  /** An empty index that takes its dimension and model from the first add(). */
  DescriptorIndex();
  DescriptorIndex(int dim, const io::ModelIdentity& model);
  ~DescriptorIndex();
  DescriptorIndex(DescriptorIndex&&) noexcept;
  DescriptorIndex& operator=(DescriptorIndex&&) noexcept;

  void setParams(const IndexParams& params);
  const IndexParams& getParams() const;

  /** Appends `set` (a map that grows). \throws InvalidInputError on a model/dimension mismatch or a name already
   *  in the index; nothing is added then. */
  void add(const io::DescriptorSet& set);

  std::size_t size() const;
  int getDimension() const;
  const io::ModelIdentity& getModel() const;
  const std::string& getName(std::size_t i) const;
  const float* getDescriptor(std::size_t i) const;
  /** Row of `name`, or nullopt. */
  std::optional<std::size_t> find(const std::string& name) const;

  void setPosition(std::size_t i, const Position& p);
  std::optional<Position> getPosition(std::size_t i) const;
  /** Attaches the position of every record whose name is in the index; returns how many matched. */
  std::size_t attachPositions(const std::vector<PositionRecord>& records);

  /** Builds the structures of the current mode now (otherwise the first search does). */
  void prepare() const;

  /** The k nearest rows of one query (`getDimension()` floats), closest first. Fewer when the index is smaller. */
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
