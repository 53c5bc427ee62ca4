// SPDX-License-Identifier: BSD-3-Clause
#include "retrieval/faiss_structure.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>
#include <numeric>
#include <random>
#include <typeinfo>

#include <faiss/IVFlib.h>
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVF.h>
#include <faiss/IndexIVFFlat.h>
#include <faiss/IndexIVFPQ.h>
#include <faiss/IndexPreTransform.h>
#include <faiss/VectorTransform.h>
#include <faiss/impl/ProductQuantizer.h>
#include <faiss/impl/FaissException.h>
#include <faiss/impl/io.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <faiss/invlists/InvertedLists.h>
#include <faiss/invlists/InvertedListsIOHook.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

namespace {

using FaissId = faiss::Index::idx_t;

// ---- inverted lists left in the .hfli mapping (IndexParams::on_disk) ----

// The lists of a loaded IVF index, pointing into the file's mapping where FAISS's "ilar" serialisation put them
// (per list: codes, then ids). What FAISS's own OnDiskInvertedLists does with a second mapping of the file; this one
// reuses the mapping the index already holds, so the file cannot change between the two.
struct MappedInvertedLists : faiss::ReadOnlyInvertedLists {
  std::vector<std::size_t> sizes;
  std::vector<const std::uint8_t*> codes;
  MappedInvertedLists(std::size_t nlist, std::size_t code_size)
      : faiss::ReadOnlyInvertedLists(nlist, code_size), sizes(nlist, 0), codes(nlist, nullptr) {}
  std::size_t list_size(std::size_t l) const override { return sizes[l]; }
  const std::uint8_t* get_codes(std::size_t l) const override { return codes[l]; }
  const FaissId* get_ids(std::size_t l) const override {
    return reinterpret_cast<const FaissId*>(codes[l] + sizes[l] * code_size);
  }
};

// FAISS's IOReader over bytes in memory (no copy), bounded: a read past the end returns short and FAISS throws.
struct MemoryReader : faiss::IOReader {
  const char* data;
  std::size_t size;
  std::size_t pos = 0;
  MemoryReader(const char* d, std::size_t n) : data(d), size(n) {}
  std::size_t operator()(void* ptr, std::size_t item, std::size_t nitems) override {
    if (item == 0) return 0;
    const std::size_t n = std::min(nitems, (size - pos) / item);
    if (n > 0) std::memcpy(ptr, data + pos, n * item);
    pos += n * item;
    return n;
  }
};

struct StringWriter : faiss::IOWriter {
  std::string out;
  std::size_t operator()(const void* ptr, std::size_t item, std::size_t nitems) override {
    out.append(static_cast<const char*>(ptr), item * nitems);
    return nitems;
  }
};

// Reads the "ilar" lists as MappedInvertedLists when read_index gets kMappedListsFlags, and writes them back in the
// "ilar" layout (so an index loaded with mapped lists saves like any other).
constexpr int kMappedListsFlags = faiss::IO_FLAG_SKIP_IVF_DATA | 0x48500000;  // "ilPH": the hook's key
struct MappedListsHook : faiss::InvertedListsIOHook {
  MappedListsHook() : faiss::InvertedListsIOHook("ilPH", typeid(MappedInvertedLists).name()) {}
  void write(const faiss::InvertedLists* ils, faiss::IOWriter* f) const override {
    auto put = [&](const void* p, std::size_t n) {
      if ((*f)(p, 1, n) != n) throw faiss::FaissException("write error");
    };
    const auto* m = static_cast<const MappedInvertedLists*>(ils);
    const std::uint32_t h = faiss::fourcc("ilar"), full = faiss::fourcc("full");
    const std::size_t nlist = m->nlist, code_size = m->code_size;
    put(&h, 4);
    put(&nlist, 8);
    put(&code_size, 8);
    put(&full, 4);
    put(&nlist, 8);
    put(m->sizes.data(), nlist * 8);
    for (std::size_t l = 0; l < nlist; ++l) put(m->codes[l], m->sizes[l] * (code_size + sizeof(FaissId)));
  }
  faiss::InvertedLists* read(faiss::IOReader*, int) const override {
    throw faiss::FaissException("mapped inverted lists are read through read_ArrayInvertedLists");
  }
  faiss::InvertedLists* read_ArrayInvertedLists(faiss::IOReader* f, int, std::size_t nlist, std::size_t code_size,
                                               const std::vector<std::size_t>& sizes) const override {
    auto* reader = dynamic_cast<MemoryReader*>(f);
    if (!reader) throw faiss::FaissException("mapped inverted lists need a MemoryReader");
    auto lists = std::make_unique<MappedInvertedLists>(nlist, code_size);
    for (std::size_t l = 0; l < nlist; ++l) {
      const std::size_t bytes = sizes[l] * (code_size + sizeof(FaissId));
      if (bytes > reader->size - reader->pos) throw faiss::FaissException("inverted lists truncated");
      lists->sizes[l] = sizes[l];
      lists->codes[l] = reinterpret_cast<const std::uint8_t*>(reader->data + reader->pos);
      reader->pos += bytes;
    }
    return lists.release();
  }
};

void registerMappedListsHook() {
  static std::once_flag once;
  std::call_once(once, [] { faiss::InvertedListsIOHook::add_callback(new MappedListsHook); });
}

// ---- structure ----

faiss::Index* innermost(faiss::Index* index) {
  while (auto* pt = dynamic_cast<faiss::IndexPreTransform*>(index)) index = pt->index;
  return index;
}

// The kinds checkFaissStructure reads; anything else is refused when it is built, not when it is loaded.
bool acceptedByReader(faiss::Index* index) {
  if (auto* pt = dynamic_cast<faiss::IndexPreTransform*>(index)) {
    for (auto* vt : pt->chain)
      if (!dynamic_cast<faiss::LinearTransform*>(vt) || dynamic_cast<faiss::PCAMatrix*>(vt) ||
          dynamic_cast<faiss::ITQMatrix*>(vt))
        return false;
    return acceptedByReader(pt->index);
  }
  if (auto* ivf = dynamic_cast<faiss::IndexIVF*>(index)) {
    const bool lists = typeid(*ivf) == typeid(faiss::IndexIVFPQ) || typeid(*ivf) == typeid(faiss::IndexIVFFlat);
    return lists && acceptedByReader(ivf->quantizer);
  }
  if (auto* hnsw = dynamic_cast<faiss::IndexHNSWFlat*>(index)) return typeid(*hnsw) == typeid(faiss::IndexHNSWFlat);
  return typeid(*index) == typeid(faiss::IndexFlatL2) || typeid(*index) == typeid(faiss::IndexFlat);
}

std::size_t powerOfTwoNear(double x) {
  return std::size_t(1) << static_cast<int>(std::lround(std::log2(std::max(x, 1.0))));
}

// FAISS's own messages carry a source location after the text; keep the first line.
std::string faissMessage(const std::exception& e) {
  std::string what = e.what();
  if (const auto* fe = dynamic_cast<const faiss::FaissException*>(&e)) what = fe->msg;
  const auto cut = what.find_first_of("\n");
  what = what.substr(0, cut);
  const auto at = what.find(" at ");
  if (what.rfind("Error: '", 0) == 0 && at != std::string::npos) what = what.substr(8, at - 9);
  return what;
}

template <typename F>
auto callFaiss(const std::string& what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const faiss::FaissException& e) {
    throw InvalidInputError(what + ": " + faissMessage(e));
  } catch (const std::bad_alloc&) {
    throw InvalidInputError(what + ": out of memory");
  }
}

}  // namespace

std::string faissFactoryString(const std::string& spec, int dim, std::size_t rows) {
  if (spec == "hnsw") return "HNSW32";
  if (spec == "ivfpq") {
    // ~4 sqrt(N) lists (FAISS's guideline), a power of two, at least 39 training points each in a full sample.
    const std::size_t lists = std::clamp<std::size_t>(powerOfTwoNear(4.0 * std::sqrt(double(rows))), 1, 65536);
    // PQ codes of one byte per 8 dimensions, 32 bytes at most (256-d descriptors), over an OPQ rotation.
    int m = std::clamp(dim / 8, 1, 32);
    while (dim % m != 0) --m;
    // From 8192 lists on, the coarse quantiser is an HNSW graph over the centres: a flat one would make adding 10M
    // rows cost 10M x 16384 x 256 multiply-adds (20 minutes on two cores) and each query 4M.
    return "OPQ" + std::to_string(m) + ",IVF" + std::to_string(lists) + (lists >= 8192 ? "_HNSW32" : "") + ",PQ" +
           std::to_string(m);
  }
  return spec;
}

FaissStructure::FaissStructure(const IndexParams& params, int dim, std::size_t rows)
    : factory_(faissFactoryString(params.faiss, dim, rows)) {
  const std::string what = "faiss structure '" + factory_ + "'";
  index_.reset(callFaiss(what, [&] { return faiss::index_factory(dim, factory_.c_str(), faiss::METRIC_L2); }));
  if (!acceptedByReader(index_.get()))
    throw InvalidInputError(what + " is not one the index file supports (flat, IVF-Flat, IVF-PQ, HNSW-Flat, behind "
                            "OPQ or other linear transforms)");
  // train_sample decides how many points train each k-means; FAISS would only print a warning per k-means.
  if (auto* ivf = faiss::ivflib::try_extract_index_ivf(index_.get())) {
    ivf->cp.min_points_per_centroid = 1;
    ivf->cp.niter = 10;
    if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(ivf)) {
      ivfpq->pq.cp.min_points_per_centroid = 1;
      // The factory asks for polysemous codes (a simulated annealing of the code order, minutes even on a small
      // map), which only a Hamming-distance pre-filter uses; this search never does.
      ivfpq->do_polysemous_training = false;
      // No precomputed tables: lists x M x 256 floats (537 MB for 16384 lists of 32-byte codes, more than the
      // codes of 10M rows take); the per-list tables are computed at query time instead.
      ivfpq->use_precomputed_table = -1;
    }
  }
  if (auto* pt = dynamic_cast<faiss::IndexPreTransform*>(index_.get()))
    for (auto* vt : pt->chain)
      if (auto* opq = dynamic_cast<faiss::OPQMatrix*>(vt)) {  // OPQ trains a PQ of its own: quiet too
        opq_pq_ = std::make_unique<faiss::ProductQuantizer>(opq->d_out, opq->M, 8);
        opq_pq_->cp.min_points_per_centroid = 1;
        opq->pq = opq_pq_.get();
        // FAISS's defaults (50 rotations, 236 PQ k-means passes over 65536 points) took most of a 13.5-minute
        // build of 1M 256-d rows on two shared cores; 10 rotations (46 passes) over 32768 points are a tenth of that.
        opq->niter = 10;
        opq->niter_pq_0 = 10;
        opq->max_train_points = 32768;
      }
  setSearchParams(params);
}

FaissStructure::~FaissStructure() = default;
FaissStructure::FaissStructure(FaissStructure&&) noexcept = default;
FaissStructure& FaissStructure::operator=(FaissStructure&&) noexcept = default;

std::size_t FaissStructure::minimumTrainingRows() const {
  if (index_->is_trained) return 0;
  std::size_t need = 1;
  if (const auto* ivf = faiss::ivflib::try_extract_index_ivf(index_.get())) {
    need = std::max<std::size_t>(need, ivf->nlist);
    if (const auto* pq = dynamic_cast<const faiss::IndexIVFPQ*>(ivf)) need = std::max<std::size_t>(need, pq->pq.ksub);
  }
  if (const auto* pt = dynamic_cast<const faiss::IndexPreTransform*>(index_.get()))
    for (const auto* vt : pt->chain)
      if (dynamic_cast<const faiss::OPQMatrix*>(vt)) need = std::max<std::size_t>(need, 256);  // its PQ's centres
  return need;
}

bool FaissStructure::isTrained() const { return index_->is_trained; }

void FaissStructure::train(const float* rows, std::size_t count, const IndexParams& params) {
  const int dim = index_->d;
  const std::size_t n = std::min<std::size_t>(count, params.train_sample);
  std::vector<std::size_t> pick(count);
  std::iota(pick.begin(), pick.end(), 0);
  if (n < count) {  // a seeded partial shuffle: the same map and seed give the same sample
    std::mt19937_64 rng(params.seed);
    for (std::size_t i = 0; i < n; ++i) std::swap(pick[i], pick[i + rng() % (count - i)]);
    pick.resize(n);
    std::sort(pick.begin(), pick.end());
  }
  std::vector<float> sample(n * dim);
  for (std::size_t i = 0; i < n; ++i) std::memcpy(&sample[i * dim], rows + pick[i] * dim, dim * sizeof(float));
  callFaiss("cannot train faiss structure '" + factory_ + "' on " + std::to_string(n) + " rows",
            [&] { index_->train(static_cast<FaissId>(n), sample.data()); });
  trained_on_ = count;
}

void FaissStructure::makeListsResident() {
  if (!lists_mapped_) return;
  auto* ivf = faiss::ivflib::extract_index_ivf(index_.get());
  auto lists = std::make_unique<faiss::ArrayInvertedLists>(ivf->nlist, ivf->code_size);
  for (std::size_t l = 0; l < ivf->nlist; ++l)
    lists->add_entries(l, ivf->invlists->list_size(l), ivf->invlists->get_ids(l), ivf->invlists->get_codes(l));
  ivf->replace_invlists(lists.release(), true);
  lists_mapped_ = false;
}

void FaissStructure::add(const float* rows, std::size_t n) {
  makeListsResident();  // a loaded structure grows on the heap
  callFaiss("cannot add to faiss structure '" + factory_ + "'",
            [&] { index_->add(static_cast<FaissId>(n), rows); });
}

std::size_t FaissStructure::size() const { return static_cast<std::size_t>(index_->ntotal); }

void FaissStructure::setSearchParams(const IndexParams& params) {
  if (auto* ivf = faiss::ivflib::try_extract_index_ivf(index_.get())) ivf->nprobe = static_cast<std::size_t>(params.nprobe);
  if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(innermost(index_.get()))) hnsw->hnsw.efSearch = params.ef_search;
  if (auto* ivf = faiss::ivflib::try_extract_index_ivf(index_.get()))
    if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(ivf->quantizer)) hnsw->hnsw.efSearch = params.ef_search;
}

std::vector<std::vector<Candidate>> FaissStructure::search(const float* queries, std::size_t nq,
                                                           std::size_t shortlist) const {
  const std::size_t k = std::min<std::size_t>(shortlist, size());
  std::vector<float> dist(nq * k);
  std::vector<FaissId> ids(nq * k);
  std::vector<std::vector<Candidate>> out(nq);
  if (k == 0) return out;
  callFaiss("faiss search", [&] {
    index_->search(static_cast<FaissId>(nq), queries, static_cast<FaissId>(k), dist.data(), ids.data());
  });
  for (std::size_t q = 0; q < nq; ++q)
    for (std::size_t j = 0; j < k; ++j)
      if (ids[q * k + j] >= 0) out[q].push_back({dist[q * k + j], static_cast<std::size_t>(ids[q * k + j])});
  return out;
}

std::string FaissStructure::serialize() const {
  StringWriter w;
  callFaiss("cannot serialise faiss structure", [&] { faiss::write_index(index_.get(), &w); });
  return std::move(w.out);
}

FaissStructure FaissStructure::load(const char* data, std::size_t size, const IndexParams& params, int dim,
                                    std::size_t rows, bool on_disk, const std::string& path) {
  checkFaissStructure(data, size, static_cast<std::size_t>(dim), rows, path);
  registerMappedListsHook();
  MemoryReader reader(data, size);
  FaissStructure s;
  try {
    const int flags = faiss::IO_FLAG_SKIP_PRECOMPUTE_TABLE | (on_disk ? kMappedListsFlags : 0);
    s.index_.reset(faiss::read_index(&reader, flags));
  } catch (const faiss::FaissException& e) {
    throw FormatError(path + ": corrupt faiss structure (" + faissMessage(e) + ")");
  } catch (const std::bad_alloc&) {
    throw FormatError(path + ": corrupt faiss structure (out of memory)");
  }
  if (reader.pos != size) throw FormatError(path + ": unexpected bytes after the faiss structure");
  if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(faiss::ivflib::try_extract_index_ivf(s.index_.get())))
    ivfpq->use_precomputed_table = -1;  // as when built
  s.factory_ = faissFactoryString(params.faiss, dim, rows);
  s.trained_on_ = rows;  // not stored: taken as trained on the map it was saved with
  s.lists_mapped_ = on_disk && faiss::ivflib::try_extract_index_ivf(s.index_.get()) != nullptr;
  s.setSearchParams(params);
  return s;
}

std::size_t FaissStructure::memoryBytes() const {
  std::size_t bytes = 0;
  std::vector<const faiss::Index*> todo{index_.get()};
  while (!todo.empty()) {
    const faiss::Index* index = todo.back();
    todo.pop_back();
    if (const auto* pt = dynamic_cast<const faiss::IndexPreTransform*>(index)) {
      for (const auto* vt : pt->chain)
        if (const auto* lt = dynamic_cast<const faiss::LinearTransform*>(vt)) bytes += lt->A.size() * sizeof(float);
      todo.push_back(pt->index);
    } else if (const auto* ivf = dynamic_cast<const faiss::IndexIVF*>(index)) {
      if (!lists_mapped_)
        for (std::size_t l = 0; l < ivf->nlist; ++l)
          bytes += ivf->invlists->list_size(l) * (ivf->code_size + sizeof(FaissId));
      if (const auto* pq = dynamic_cast<const faiss::IndexIVFPQ*>(ivf))
        bytes += (pq->pq.centroids.size() + pq->precomputed_table.size()) * sizeof(float);
      todo.push_back(ivf->quantizer);
    } else if (const auto* hnsw = dynamic_cast<const faiss::IndexHNSW*>(index)) {
      bytes += hnsw->hnsw.neighbors.size() * 4 + hnsw->hnsw.offsets.size() * 8 + hnsw->hnsw.levels.size() * 4;
      todo.push_back(hnsw->storage);
    } else if (const auto* flat = dynamic_cast<const faiss::IndexFlatCodes*>(index)) {
      bytes += flat->codes.size();
    }
  }
  return bytes;
}

double FaissStructure::bytesPerRow() const {
  const faiss::Index* inner = innermost(index_.get());
  if (const auto* ivf = dynamic_cast<const faiss::IndexIVF*>(inner)) return double(ivf->code_size + sizeof(FaissId));
  if (const auto* hnsw = dynamic_cast<const faiss::IndexHNSW*>(inner)) {
    const double links = size() ? double(hnsw->hnsw.neighbors.size()) * 4 / double(size()) : 0.0;
    return double(hnsw->storage->d) * sizeof(float) + links;
  }
  return double(index_->d) * sizeof(float);
}

std::string FaissStructure::describe() const {
  std::string s = factory_;
  if (const auto* ivf = faiss::ivflib::try_extract_index_ivf(index_.get()))
    s += ": " + std::to_string(ivf->nlist) + " inverted lists, " + std::to_string(ivf->code_size) + " B codes, lists " +
         (lists_mapped_ ? "in the file's mapping" : "on the heap");
  if (!index_->is_trained) s += " (not trained)";
  return s;
}

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
