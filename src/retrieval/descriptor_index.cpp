// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/retrieval/descriptor_index.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include <flann/flann.hpp>
#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/limits.h>

#include "io/descriptor_file_codec.h"
#include "io/mapped_file.h"
#include "io/model_identity_json.h"
#include "io/reader_guard.h"
#include "retrieval/exact_search.h"
#include "retrieval/faiss_structure.h"
#include "retrieval/flann_structure.h"
#include "retrieval/index_params_json.h"
#include "retrieval/int8_scan.h"
#include "retrieval/name_table.h"

namespace pcl_hfl {
namespace retrieval {

namespace {

constexpr char kMagic[8] = {'P', 'H', 'F', 'L', 'I', 'N', 'D', 'X'};
// Version 2 appends the serialised FLANN structure (kdtree/kmeans) after the rows; version 3 adds an orientation
// (qx qy qz qw) after the x y z of the position records that have one (flag 4); version 4 may hold a FAISS index in
// the structure section (faiss mode), refused by older readers by its version. Older files still load.
constexpr std::uint32_t kVersion = 4;
// Position record flags, as stored in the file.
constexpr std::uint8_t kKnown = 1, kHasZ = 2, kHasOrientation = 4;
constexpr std::size_t kPayloadAlignment = 64;

std::vector<Match> toMatches(const std::vector<detail::Candidate>& cands) {
  std::vector<Match> out;
  out.reserve(cands.size());
  for (const auto& c : cands) out.push_back({c.index, std::sqrt(std::max(c.dist, 0.0f))});
  return out;
}

}  // namespace

struct DescriptorIndex::Impl {
  int dim = 0;
  io::ModelIdentity model;
  IndexParams params;
  detail::NameTable names;
  // Rows live either in `owned` or, for a loaded index, in the file's mapping (`rows` points at one of them), so a
  // loaded int8 index keeps only codes, norms and names in RAM. add() copies mapped rows into `owned` first.
  std::vector<float> owned;
  std::unique_ptr<io::MappedFile> mapping;
  const float* rows = nullptr;
  std::vector<float> norms;
  // Positions: x y z and the file's flags per row; orientations (qx qy qz qw) are allocated with the first one, so a
  // map of positions only does not pay for them.
  std::vector<std::array<double, 3>> xyz;
  std::vector<std::uint8_t> position_flags;
  std::vector<std::array<double, 4>> orientations;

  // Search structures, rebuilt lazily after changes. FLANN keeps pointers into `rows`, so any add() drops it.
  mutable std::mutex build_mutex;
  mutable std::unique_ptr<flann::NNIndex<flann::L2<float>>> flann_index;
  mutable detail::Int8Codes codes;
  // faiss mode: trained once there are enough rows (searches are exact before), extended by later adds.
  mutable std::unique_ptr<detail::FaissStructure> faiss;

  std::size_t size() const { return names.size(); }
  bool usesFlann() const { return params.mode == SearchMode::kKdTree || params.mode == SearchMode::kKMeans; }
  /** faiss mode with a trained structure over every row (otherwise searches are exact). */
  bool faissReady() const { return params.mode == SearchMode::kFaiss && faiss && faiss->size() == size(); }
  std::size_t rowBytes() const { return size() * dim * sizeof(float); }
  /** Offset of the rows in the mapped file (only with a mapping). */
  std::size_t rowsOffset() const { return reinterpret_cast<const char*>(rows) - mapping->data(); }

  // Appends rows (`fresh_names.size()` rows of `d` floats at `data`) after checking model, dimension and names;
  // nothing changes when a check fails.
  void append(int d, const io::ModelIdentity& of_model, const std::vector<std::string>& fresh_names,
              const float* data) {
    if (dim == 0 && names.empty()) {
      dim = d;
      model = of_model;
      codes = detail::Int8Codes(d);
    }
    if (d != dim)
      throw InvalidInputError("dimension mismatch: index has " + std::to_string(dim) + ", descriptors have " +
                              std::to_string(d));
    if (of_model != model)
      throw InvalidInputError("model mismatch: index [" + model.toString() + "] vs descriptors [" +
                              of_model.toString() + "]");
    std::lock_guard<std::mutex> lock(build_mutex);
    appendNames(fresh_names);  // throws before anything changes on a duplicate
    const std::size_t n = fresh_names.size();
    flann_index.reset();
    if (faiss) faiss->makeListsResident();  // its lists may be in the mapping that goes away
    if (mapping) {
      owned.assign(rows, rows + (size() - n) * dim);
      mapping.reset();
    }
    owned.insert(owned.end(), data, data + n * dim);
    rows = owned.data();
    const auto new_norms = detail::squaredNorms(data, n, dim);
    norms.insert(norms.end(), new_norms.begin(), new_norms.end());
  }

  // Registers new names; nothing changes when one is a duplicate.
  void appendNames(const std::vector<std::string>& fresh_names) {
    names.append(fresh_names);
    resizePositions();
  }

  // Unknown positions for the rows that have none yet.
  void resizePositions() {
    xyz.resize(size());
    position_flags.resize(size(), 0);
    if (!orientations.empty()) orientations.resize(size());
  }

  void setPosition(std::size_t i, const Position& p) {
    xyz[i] = {p.x, p.y, p.z};
    position_flags[i] = kKnown | (p.has_z ? kHasZ : 0) | (p.has_orientation ? kHasOrientation : 0);
    if (p.has_orientation) {
      if (orientations.empty()) orientations.resize(size(), {0.0, 0.0, 0.0, 1.0});
      orientations[i] = {p.qx, p.qy, p.qz, p.qw};
    }
  }

  std::optional<Position> position(std::size_t i) const {
    const std::uint8_t f = position_flags[i];
    if (!(f & kKnown)) return std::nullopt;
    Position p;
    p.x = xyz[i][0], p.y = xyz[i][1], p.z = xyz[i][2], p.has_z = (f & kHasZ) != 0;
    if (f & kHasOrientation) {
      p.qx = orientations[i][0], p.qy = orientations[i][1], p.qz = orientations[i][2], p.qw = orientations[i][3];
      p.has_orientation = true;
    }
    return p;
  }

  void buildSearchStructure() const {
    std::lock_guard<std::mutex> lock(build_mutex);
    if (params.mode == SearchMode::kInt8) {
      if (codes.size() < size()) {
        codes.extend(rows, size());
        // The scan needs only the codes; re-ranking touches a shortlist of mapped rows per query.
        if (mapping) mapping->release(rowsOffset(), rowBytes());
      }
    } else if (usesFlann() && !flann_index && size() > 0) {
      flann::seed_random(params.seed);
      flann_index = newFlannIndex();
      flann_index->buildIndex();
    } else if (params.mode == SearchMode::kFaiss && size() > 0 && (!faiss || faiss->size() < size())) {
      buildFaiss();
    }
  }

  // Creates, trains (on a sample) and extends the FAISS structure up to every row; leaves it untrained while the
  // map is smaller than its training needs. A map that grew 8-fold since a training on fewer rows than the sample
  // (one built scan by scan) is trained afresh, so its lists and codes fit what the map has become.
  void buildFaiss() const {
    const bool outgrown = faiss && faiss->isTrained() && faiss->trainedOn() < params.train_sample &&
                          size() >= 8 * faiss->trainedOn();
    if (!faiss || !faiss->isTrained() || outgrown) {
      auto fresh = std::make_unique<detail::FaissStructure>(params, dim, size());  // presets size to the map
      if (size() >= fresh->minimumTrainingRows()) fresh->train(rows, size(), params);
      faiss = std::move(fresh);
      if (!faiss->isTrained()) return;
    }
    faiss->add(rows + faiss->size() * dim, size() - faiss->size());
    if (mapping) mapping->release(rowsOffset(), rowBytes());  // training and adding read every row once
  }

  // A FLANN index of the current mode over `rows`, not built.
  std::unique_ptr<flann::NNIndex<flann::L2<float>>> newFlannIndex() const {
    flann::Matrix<float> m(const_cast<float*>(rows), size(), dim);
    if (params.mode == SearchMode::kKdTree)
      return std::make_unique<flann::KDTreeIndex<flann::L2<float>>>(m, flann::KDTreeIndexParams(params.kdtree_trees));
    return std::make_unique<flann::KMeansIndex<flann::L2<float>>>(
        m, flann::KMeansIndexParams(params.kmeans_branching, params.kmeans_iterations, flann::FLANN_CENTERS_KMEANSPP));
  }

  // FLANN's own serialisation of the built structure (the rows are not included), empty in the other modes. Saved
  // with the index because a kd-tree cannot be rebuilt identically: FLANN shuffles it from std::random_device.
  std::string serializedStructure() const {
    if (params.mode == SearchMode::kFaiss) {
      buildSearchStructure();
      return faissReady() ? faiss->serialize() : std::string();
    }
    if (!usesFlann()) return {};
    buildSearchStructure();
    if (!flann_index) return {};
    char* buffer = nullptr;
    std::size_t length = 0;
    FILE* f = open_memstream(&buffer, &length);
    if (!f) throw IOError("cannot serialise the search structure (out of memory)");
    flann_index->saveIndex(f);
    const bool ok = std::fclose(f) == 0;
    std::string out = ok && buffer ? std::string(buffer, length) : std::string();
    std::free(buffer);
    if (!ok) throw IOError("cannot serialise the search structure");
    return out;
  }

  // FLANN's loader trusts its input (and throws from a destructor when it ends early), so it only sees a structure
  // that checkFlannStructure has read through first.
  void loadFlann(const char* data, std::size_t length, const std::string& path) {
    detail::checkFlannStructure(data, length, params, size(), static_cast<std::size_t>(dim), path);
    const std::unique_ptr<FILE, int (*)(FILE*)> f(fmemopen(const_cast<char*>(data), length, "rb"), &std::fclose);
    if (!f) throw IOError(path + ": cannot read the search structure");
    auto index = newFlannIndex();
    index->loadIndex(f.get());
    flann_index = std::move(index);
  }

  std::vector<std::vector<Match>> exact(const float* queries, std::size_t nq, int k) const {
    const auto cands = detail::exactKnn(rows, norms.data(), size(), dim, queries, nq, static_cast<std::size_t>(k));
    std::vector<std::vector<Match>> out(nq);
    for (std::size_t q = 0; q < nq; ++q) out[q] = toMatches(cands[q]);
    return out;
  }

  std::size_t shortlist(int k) const { return std::max<std::size_t>(static_cast<std::size_t>(params.rerank), k); }

  std::vector<Match> int8Search(const float* query, int k) const {
    return rerank(query, codes.scan(query, norms.data(), shortlist(k)), k);
  }

  std::vector<std::vector<Match>> faissSearch(const float* queries, std::size_t nq, int k) const {
    const auto approx = faiss->search(queries, nq, shortlist(k));
    std::vector<std::vector<Match>> out(nq);
    for (std::size_t q = 0; q < nq; ++q) out[q] = rerank(queries + q * dim, approx[q], k);
    return out;
  }

  // The k best of a shortlist by exact float32 distance.
  std::vector<Match> rerank(const float* query, const std::vector<detail::Candidate>& approx, int k) const {
    detail::TopK sel(static_cast<std::size_t>(k));
    std::vector<float> row(mapping ? dim : 0);
    const std::size_t row_bytes = dim * sizeof(float);
    for (const auto& c : approx) {
      const float* r = rows + c.index * dim;
      if (mapping) {  // a loaded index re-ranks from the file, so only the codes stay resident
        mapping->readAt(rowsOffset() + c.index * row_bytes, row_bytes, row.data());
        r = row.data();
      }
      sel.push(detail::squaredDistance(query, r, dim), c.index);
    }
    return toMatches(sel.take());
  }

  std::vector<std::vector<Match>> flannSearch(const float* queries, std::size_t nq, int k) const {
    const std::size_t kk = std::min<std::size_t>(static_cast<std::size_t>(k), size());
    std::vector<std::size_t> idx(nq * kk);
    std::vector<float> dist(nq * kk);
    flann::Matrix<float> qm(const_cast<float*>(queries), nq, dim);
    flann::Matrix<std::size_t> im(idx.data(), nq, kk);
    flann::Matrix<float> dm(dist.data(), nq, kk);
    // FLANN's kd-tree prints a warning to stdout for unlimited checks; checking every point is the same search.
    const bool unlimited_kdtree = params.mode == SearchMode::kKdTree && params.checks < 0;
    flann::SearchParams sp(unlimited_kdtree ? static_cast<int>(std::min<std::size_t>(size(), INT32_MAX)) : params.checks);
    sp.cores = 0;  // OpenMP over queries
    flann_index->knnSearch(qm, im, dm, kk, sp);
    std::vector<std::vector<Match>> out(nq);
    for (std::size_t q = 0; q < nq; ++q)
      for (std::size_t j = 0; j < kk; ++j)
        if (idx[q * kk + j] < size()) out[q].push_back({idx[q * kk + j], std::sqrt(std::max(dist[q * kk + j], 0.0f))});
    return out;
  }
};

DescriptorIndex::DescriptorIndex() : impl_(new Impl) {}

DescriptorIndex::DescriptorIndex(int dim, const io::ModelIdentity& model) : impl_(new Impl) {
  if (dim <= 0) throw InvalidInputError("index dimension must be positive, got " + std::to_string(dim));
  impl_->dim = dim;
  impl_->model = model;
  impl_->codes = detail::Int8Codes(dim);
}

DescriptorIndex::~DescriptorIndex() = default;
DescriptorIndex::DescriptorIndex(DescriptorIndex&&) noexcept = default;
DescriptorIndex& DescriptorIndex::operator=(DescriptorIndex&&) noexcept = default;

void DescriptorIndex::setParams(const IndexParams& params) {
  validate(params);
  std::lock_guard<std::mutex> lock(impl_->build_mutex);
  const IndexParams old = impl_->params;
  impl_->params = params;
  if (impl_->faiss) {
    if (old.mode != params.mode || old.faiss != params.faiss || old.train_sample != params.train_sample ||
        old.seed != params.seed)
      impl_->faiss.reset();
    else
      impl_->faiss->setSearchParams(params);
  }
  if (old.mode != params.mode || old.kdtree_trees != params.kdtree_trees ||
      old.kmeans_branching != params.kmeans_branching || old.kmeans_iterations != params.kmeans_iterations ||
      old.seed != params.seed)
    impl_->flann_index.reset();
  if (params.mode != SearchMode::kInt8) impl_->codes.clear();
}

const IndexParams& DescriptorIndex::getParams() const { return impl_->params; }

void DescriptorIndex::add(const io::DescriptorSet& set) {
  set.validate();
  impl_->append(set.descriptor_size, set.model, set.names, set.data.data());
}

void DescriptorIndex::add(const DescriptorIndex& other) {
  if (&other == this) throw InvalidInputError("cannot add an index to itself");
  const Impl& o = *other.impl_;
  if (o.size() == 0) return;
  const std::size_t first = size();
  std::vector<std::string> names(o.size());
  for (std::size_t i = 0; i < o.size(); ++i) names[i] = o.names[i];
  impl_->append(o.dim, o.model, names, o.rows);
  for (std::size_t i = 0; i < o.size(); ++i)
    if (const auto p = o.position(i)) impl_->setPosition(first + i, *p);
}

std::size_t DescriptorIndex::size() const { return impl_->size(); }
int DescriptorIndex::getDescriptorSize() const { return impl_->dim; }
const io::ModelIdentity& DescriptorIndex::getModel() const { return impl_->model; }
std::string DescriptorIndex::getName(std::size_t i) const {
  if (i >= size()) throw InvalidInputError("row " + std::to_string(i) + " out of range");
  return std::string(impl_->names[i]);
}
const float* DescriptorIndex::getDescriptor(std::size_t i) const {
  if (i >= size()) throw InvalidInputError("row " + std::to_string(i) + " out of range");
  return impl_->rows + i * impl_->dim;
}

std::optional<std::size_t> DescriptorIndex::find(const std::string& name) const {
  return impl_->names.find(name);
}

void DescriptorIndex::setPosition(std::size_t i, const Position& p) {
  if (i >= size()) throw InvalidInputError("row " + std::to_string(i) + " out of range");
  impl_->setPosition(i, validatedPosition(p));
}

std::optional<Position> DescriptorIndex::getPosition(std::size_t i) const {
  if (i >= size()) return std::nullopt;
  return impl_->position(i);
}

std::size_t DescriptorIndex::attachPositions(const std::vector<PositionRecord>& records) {
  std::size_t matched = 0;
  for (const auto& r : records)
    if (const auto row = find(r.name)) {
      setPosition(*row, r.position);
      ++matched;
    }
  return matched;
}

void DescriptorIndex::buildSearchStructure() const { impl_->buildSearchStructure(); }

std::string DescriptorIndex::describeSearchStructure() const {
  const Impl& m = *impl_;
  switch (m.params.mode) {
    case SearchMode::kExact: return {};
    case SearchMode::kKdTree:
    case SearchMode::kKMeans:
      return m.flann_index ? "FLANN structure, " + std::to_string(m.flann_index->usedMemory()) + " B" : "not built";
    case SearchMode::kInt8: return "int8 codes of " + std::to_string(m.codes.size()) + " rows";
    case SearchMode::kFaiss:
      return m.faissReady() ? m.faiss->describe() : "not trained yet (too few rows: searches are exact until then)";
  }
  return {};
}

std::vector<Match> DescriptorIndex::search(const float* query, int k) const {
  return std::move(search(query, 1, k).front());
}

std::vector<std::vector<Match>> DescriptorIndex::search(const float* queries, std::size_t num_queries, int k) const {
  if (k < 1) throw InvalidInputError("k must be >= 1, got " + std::to_string(k));
  if (size() == 0 || num_queries == 0) return std::vector<std::vector<Match>>(num_queries);
  impl_->buildSearchStructure();
  switch (impl_->params.mode) {
    case SearchMode::kExact:
      return impl_->exact(queries, num_queries, k);
    case SearchMode::kKdTree:
    case SearchMode::kKMeans:
      return impl_->flannSearch(queries, num_queries, k);
    case SearchMode::kFaiss:
      if (impl_->faissReady()) return impl_->faissSearch(queries, num_queries, k);
      return impl_->exact(queries, num_queries, k);  // too few rows to train yet
    case SearchMode::kInt8: {
      std::vector<std::vector<Match>> out(num_queries);
      for (std::size_t q = 0; q < num_queries; ++q) out[q] = impl_->int8Search(queries + q * impl_->dim, k);
      return out;
    }
  }
  return {};
}

std::vector<std::vector<Match>> DescriptorIndex::searchExact(const float* queries, std::size_t num_queries,
                                                             int k) const {
  if (k < 1) throw InvalidInputError("k must be >= 1, got " + std::to_string(k));
  return impl_->exact(queries, num_queries, k);
}

std::size_t DescriptorIndex::memoryBytes() const {
  const Impl& m = *impl_;
  std::size_t bytes = m.owned.capacity() * sizeof(float) + m.norms.capacity() * sizeof(float) +
                      m.xyz.capacity() * sizeof(m.xyz[0]) + m.position_flags.capacity() +
                      m.orientations.capacity() * sizeof(m.orientations[0]) + m.codes.memoryBytes() +
                      m.names.memoryBytes();
  if (m.flann_index) bytes += m.flann_index->usedMemory();
  if (m.faiss) bytes += m.faiss->memoryBytes();
  return bytes;
}

void DescriptorIndex::save(const std::string& path) const {
  const Impl& m = *impl_;
  // Header, names and positions are assembled in memory; the rows are streamed from where they live (heap or the
  // loaded file's mapping), so saving a large map does not hold a second copy of them.
  std::string head;
  head.reserve(256 + m.size() * 40);
  io::codec::Writer w(head);
  w.bytes(kMagic, sizeof(kMagic));
  w.put<std::uint32_t>(kVersion);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(m.dim));
  w.put<std::uint64_t>(m.size());
  const nlohmann::json meta{{"model", io::toJson(m.model)}, {"params", toJson(m.params)}};
  w.string(meta.dump());
  for (std::size_t i = 0; i < m.size(); ++i) w.string(m.names[i]);
  for (std::size_t i = 0; i < m.size(); ++i) {
    const std::uint8_t flags = m.position_flags[i];
    w.put<std::uint8_t>(flags);
    for (double v : m.xyz[i]) w.put<double>(v);
    if (flags & kHasOrientation)
      for (double v : m.orientations[i]) w.put<double>(v);
  }
  w.padTo(kPayloadAlignment);
  const char* rows = reinterpret_cast<const char*>(m.rows);
  const std::string structure = m.serializedStructure();
  const std::uint64_t structure_bytes = structure.size();
  std::uint32_t crc = io::codec::crc32(rows, m.rowBytes(), io::codec::crc32(head.data(), head.size()));
  crc = io::codec::crc32(reinterpret_cast<const char*>(&structure_bytes), sizeof(structure_bytes), crc);
  crc = io::codec::crc32(structure.data(), structure.size(), crc);
  io::AtomicFileWriter file(path);
  std::ostream& out = file.stream();
  out.write(head.data(), static_cast<std::streamsize>(head.size()));
  out.write(rows, static_cast<std::streamsize>(m.rowBytes()));
  out.write(reinterpret_cast<const char*>(&structure_bytes), sizeof(structure_bytes));
  out.write(structure.data(), static_cast<std::streamsize>(structure.size()));
  out.write(reinterpret_cast<const char*>(&crc), sizeof(crc));
  file.commit();
}

DescriptorIndex DescriptorIndex::load(const std::string& path) {
  return io::guardReader(path, [&]() -> DescriptorIndex {
    // Parsed in place from a read-only mapping; the float32 rows stay there (see Impl::rows).
    auto mapping = std::make_unique<io::MappedFile>(path);
    const char* bytes = mapping->data();
    const std::size_t size = mapping->size();
    io::codec::Reader r(bytes, size, path);
    if (size < sizeof(kMagic) || std::memcmp(bytes, kMagic, sizeof(kMagic)) != 0)
      throw FormatError(path + ": not a pcl_hfl index file (bad magic)");
    r.take(sizeof(kMagic), "magic");
    const auto version = r.get<std::uint32_t>("version");
    if (version == 0 || version > kVersion)
      throw FormatError(path + ": unsupported index version " + std::to_string(version));
    const auto dim = r.get<std::uint32_t>("dimension");
    const auto count = r.get<std::uint64_t>("count");
    if (dim == 0 || dim > kMaxDescriptorSize) throw FormatError(path + ": implausible dimension " + std::to_string(dim));
    if (count > r.remaining() / 29) throw FormatError(path + ": truncated file (header claims " + std::to_string(count) +
                                                      " descriptors)");
    io::ModelIdentity model;
    IndexParams params;
    try {
      const auto meta = nlohmann::json::parse(r.string("metadata"));
      model = io::modelIdentityFromJson(meta.at("model"), path);
      params = indexParamsFromJson(meta.at("params"), path + ": index parameters");
      validate(params);
    } catch (const nlohmann::json::exception& e) {
      throw FormatError(path + ": corrupt index metadata (" + io::clipped(e.what(), 100) + ")");
    } catch (const InvalidInputError& e) {
      throw FormatError(path + ": bad index parameters (" + e.what() + ")");
    }
    // Names and positions go straight into the index (a large map's would otherwise be held twice while loading).
    DescriptorIndex index(static_cast<int>(dim), model);
    Impl& m = *index.impl_;
    {  // room for exactly these names (growing by doubling would leave up to half of the buffer unused)
      io::codec::Reader lengths = r;
      std::size_t chars = 0;
      for (std::uint64_t i = 0; i < count; ++i) chars += lengths.stringView("descriptor name").size();
      m.names.reserve(static_cast<std::size_t>(count), chars);
    }
    try {  // the rules of every descriptor file
      for (std::uint64_t i = 0; i < count; ++i) {
        const std::string_view name = r.stringView("descriptor name");
        io::validateDescriptorName(std::string(name));
        m.names.push_back(name);
      }
    } catch (const InvalidInputError& e) {
      throw FormatError(path + ": " + e.what());
    }
    m.resizePositions();
    for (std::size_t i = 0; i < count; ++i) {
      const std::size_t record = r.position();
      const auto flags = r.get<std::uint8_t>("position flags");
      Position p;
      p.x = r.get<double>("position");
      p.y = r.get<double>("position");
      p.z = r.get<double>("position");
      p.has_z = (flags & kHasZ) != 0;
      // Flags 0 (unknown), 1 (x, y), 3 (x, y, z) or, from version 3, 7 (a pose); a known position is finite and a
      // pose's quaternion has unit norm, as the writers insist.
      const std::uint8_t most = version >= 3 ? (kKnown | kHasZ | kHasOrientation) : (kKnown | kHasZ);
      const bool valid_flags = flags == 0 || flags == kKnown || flags == (kKnown | kHasZ) || flags == most;
      if (valid_flags && (flags & kHasOrientation)) {
        p.qx = r.get<double>("orientation");
        p.qy = r.get<double>("orientation");
        p.qz = r.get<double>("orientation");
        p.qw = r.get<double>("orientation");
        p.has_orientation = true;
      }
      bool valid = valid_flags;
      if (valid && flags != 0) {
        try {
          validatedPosition(p);
          valid = !p.has_orientation || std::abs(p.qx * p.qx + p.qy * p.qy + p.qz * p.qz + p.qw * p.qw - 1.0) < 1e-9;
        } catch (const InvalidInputError&) {
          valid = false;
        }
      }
      if (!valid) throw FormatError(path + ": bad position record at offset " + std::to_string(record));
      if (flags & kKnown) m.setPosition(i, p);
    }
    r.skipTo(kPayloadAlignment, "padding");
    const std::size_t payload = static_cast<std::size_t>(count) * dim * sizeof(float);
    const char* values = r.take(payload, "descriptor payload");
    std::uint64_t structure_bytes = 0;
    const char* structure = nullptr;
    if (version >= 2) {
      structure_bytes = r.get<std::uint64_t>("search structure size");
      structure = r.take(static_cast<std::size_t>(structure_bytes), "search structure");
    }
    r.get<std::uint32_t>("checksum");
    if (r.remaining() != 0) throw FormatError(path + ": unexpected bytes after the checksum");
    io::codec::verifyTrailingCrc(bytes, size, path);

    if (structure_bytes > 0 && params.mode != SearchMode::kKdTree && params.mode != SearchMode::kKMeans &&
        params.mode != SearchMode::kFaiss)
      throw FormatError(path + ": a search structure in " + toString(params.mode) + " mode");

    m.rows = reinterpret_cast<const float*>(values);  // 64-byte aligned in the file, and mmap is page aligned
    m.norms = detail::squaredNorms(m.rows, count, m.dim);
    try {  // a NaN or infinite value makes the row's norm so: only those rows need a look
      for (std::size_t i = 0; i < count; ++i)
        if (!std::isfinite(m.norms[i])) io::validateDescriptorValues(m.rows + i * m.dim, m.dim, std::string(m.names[i]));
    } catch (const InvalidInputError& e) {
      throw FormatError(path + ": " + e.what());
    }
    m.mapping = std::move(mapping);
    index.setParams(params);
    if (structure_bytes > 0 && params.mode == SearchMode::kFaiss)
      m.faiss = std::make_unique<detail::FaissStructure>(detail::FaissStructure::load(
          structure, static_cast<std::size_t>(structure_bytes), params, m.dim, count, params.on_disk, path));
    else if (structure_bytes > 0)
      m.loadFlann(structure, static_cast<std::size_t>(structure_bytes), path);
    if (params.mode == SearchMode::kInt8) index.buildSearchStructure();  // encode now, and drop the rows from RSS
    if (m.faissReady()) {  // the checks read every row and list once: only the probed lists and re-ranked rows return
      m.mapping->release(m.rowsOffset(), m.rowBytes());
      if (params.on_disk) m.mapping->release(static_cast<std::size_t>(structure - bytes), structure_bytes);
    }
    return index;
  });
}

}  // namespace retrieval
}  // namespace pcl_hfl
