// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The faiss search mode: a FAISS index (Debian's libfaiss 1.7) over the rows of a DescriptorIndex, FAISS id i = row
// i. Built from IndexParams::faiss (a preset or a FAISS index_factory string), trained on a seeded sample of the
// rows, grown in place, stored in the .hfli structure section in FAISS's own serialisation. The section is read
// only after checkFaissStructure has walked it, and a loaded IVF index may keep its inverted lists in the file's
// mapping (IndexParams::on_disk) instead of the heap.
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/retrieval/index_params.h>

#include "retrieval/top_k.h"

namespace faiss {
struct Index;
struct ProductQuantizer;
}

namespace pcl_hfl {
namespace retrieval {
namespace detail {

/** The FAISS index_factory string of `spec` for a map of `rows` rows of `dim` floats: presets ("ivfpq", "hnsw")
 *  are expanded (ivfpq sizes its inverted file to the map), anything else is taken as a factory string. */
std::string faissFactoryString(const std::string& spec, int dim, std::size_t rows);

class FaissStructure {
 public:
  /** An untrained structure of `params.faiss` for `dim`-float rows, sized for a map of `rows` rows.
   *  \throws InvalidInputError for a factory string FAISS refuses or a structure the .hfli reader does not accept. */
  FaissStructure(const IndexParams& params, int dim, std::size_t rows);
  ~FaissStructure();
  FaissStructure(FaissStructure&&) noexcept;
  FaissStructure& operator=(FaissStructure&&) noexcept;

  /** Rows needed before train() can run: FAISS's k-means needs at least as many points as centres (0: none). */
  std::size_t minimumTrainingRows() const;
  bool isTrained() const;
  /** Rows of the map when it was trained (a loaded structure: the rows it was saved with). */
  std::size_t trainedOn() const { return trained_on_; }
  /** Trains on a sample of `params.train_sample` of the `count` rows, drawn with `params.seed` (all when fewer).
   *  \throws InvalidInputError when FAISS refuses (too few rows). */
  void train(const float* rows, std::size_t count, const IndexParams& params);
  /** Appends `n` rows (ids size() .. size() + n - 1). Inverted lists kept in a file mapping move to the heap first. */
  void add(const float* rows, std::size_t n);
  /** Copies inverted lists kept in a file mapping to the heap (before the mapping goes away). */
  void makeListsResident();
  std::size_t size() const;
  /** Applies the search-time parameters (nprobe, ef_search); not thread-safe against search(). */
  void setSearchParams(const IndexParams& params);

  /** For each of `nq` queries the `shortlist` best rows by FAISS's squared distance (approximate for compressed
   *  codes), ascending; ids FAISS leaves empty (-1) are dropped. Parallel over queries (OpenMP). */
  std::vector<std::vector<Candidate>> search(const float* queries, std::size_t nq, std::size_t shortlist) const;

  /** FAISS's serialisation (write_index). */
  std::string serialize() const;
  /** Reads a section written by serialize() after checkFaissStructure has accepted it. With `on_disk` the inverted
   *  lists stay where they are in `data` (which must outlive this structure: the file's mapping). \throws FormatError
   *  naming \p path. */
  static FaissStructure load(const char* data, std::size_t size, const IndexParams& params, int dim, std::size_t rows,
                             bool on_disk, const std::string& path);

  /** Heap bytes of the structure (codes, ids, quantizers, graph); inverted lists left in a mapping are not counted. */
  std::size_t memoryBytes() const;
  /** Bytes per row of the codes and ids the search scans (the compressed size of one descriptor). */
  double bytesPerRow() const;
  /** One line, e.g. "OPQ32_128,IVF4096,PQ32: 4096 inverted lists, 32 B codes, lists on the heap". */
  std::string describe() const;

 private:
  FaissStructure() = default;
  std::unique_ptr<faiss::Index> index_;
  std::unique_ptr<faiss::ProductQuantizer> opq_pq_;  ///< what an OPQ transform trains with (until trained)
  std::string factory_;
  bool lists_mapped_ = false;
  std::size_t trained_on_ = 0;
};

/** \throws FormatError naming \p path unless \p data holds exactly one FAISS index of the kinds this reader accepts
 *  (flat, IVF-Flat, IVF-PQ, HNSW-Flat, optionally behind linear transforms such as OPQ), L2, over \p rows rows of
 *  \p dim values, with every size, list and graph link in range: FAISS's reader sizes vectors from the file and
 *  its search trusts list ids and graph links. */
void checkFaissStructure(const char* data, std::size_t size, std::size_t dim, std::size_t rows,
                         const std::string& path);

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
