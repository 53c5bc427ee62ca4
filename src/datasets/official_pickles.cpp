// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/official_pickles.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <type_traits>
#include <unordered_map>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/pickle.h"

namespace pcl_hfl {
namespace datasets {
namespace {

namespace fs = std::filesystem;
using io::NdArray;
using io::PickleDict;
using io::PickleValue;

PickleValue loadPickle(const std::string& path) {
  const std::string bytes = io::readFile(path);
  return io::unpickleDataset(bytes.data(), bytes.size(), path);
}

// Accessors that name the file and the element in their errors.
struct Reader {
  const std::string& path;

  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError("'" + path + "' is not an official dataset pickle: " + what);
  }
  const PickleValue& field(const PickleDict& d, const char* name, const std::string& where) const {
    const PickleValue* v = d.find(name);
    if (!v) fail(where + " has no '" + name + "'");
    return *v;
  }
  double number(const PickleValue& v, const std::string& where) const {
    if (v.kind() != PickleValue::Kind::Double && !v.isInt()) fail(where + " is not a number");
    return v.toDouble();
  }
  std::int64_t integer(const PickleValue& v, const std::string& where) const {
    if (!v.isInt()) fail(where + " is not an integer");
    return v.toInt();
  }
  const std::string& string(const PickleValue& v, const std::string& where) const {
    if (!v.isString()) fail(where + " is not a string");
    return v.toString();
  }
  // A 1-D numpy array (or list) of integers / of numbers.
  template <typename T>
  std::vector<T> values(const PickleValue& v, const std::string& where) const {
    std::vector<T> out;
    if (v.kind() == PickleValue::Kind::List) {
      for (const auto& item : v.toList()) out.push_back(static_cast<T>(std::is_integral<T>::value ? integer(item, where) : number(item, where)));
      return out;
    }
    if (!v.isArray() || v.toArray().shape.size() != 1) fail(where + " is not a 1-D array");
    const NdArray& a = v.toArray();
    const bool integral_type = a.dtype() == io::ScalarType::kInt64 || a.dtype() == io::ScalarType::kInt32 ||
                               a.dtype() == io::ScalarType::kInt16 || a.dtype() == io::ScalarType::kInt8 ||
                               a.dtype() == io::ScalarType::kUInt8;
    const bool float_type = a.dtype() == io::ScalarType::kFloat64 || a.dtype() == io::ScalarType::kFloat32;
    if (std::is_integral<T>::value ? !integral_type : !(float_type || integral_type))
      fail(where + " has elements of type " + io::toString(a.dtype()));
    const std::size_t size = io::elementSize(a.dtype());
    for (std::int64_t i = 0; i < a.shape[0]; ++i) {
      const char* p = a.storage->data + (a.offset + i * a.strides[0]) * static_cast<std::int64_t>(size);
      out.push_back(static_cast<T>(element(p, a.dtype())));
    }
    return out;
  }
  static double element(const char* p, io::ScalarType type) {
    auto as = [p](auto v) {
      std::memcpy(&v, p, sizeof v);
      return static_cast<double>(v);
    };
    switch (type) {
      case io::ScalarType::kFloat64: return as(double());
      case io::ScalarType::kFloat32: return as(float());
      case io::ScalarType::kInt64: return as(std::int64_t());
      case io::ScalarType::kInt32: return as(std::int32_t());
      case io::ScalarType::kInt16: return as(std::int16_t());
      case io::ScalarType::kInt8: return as(std::int8_t());
      default: return as(std::uint8_t());
    }
  }
};

PickleValue int64Array(const std::vector<std::int64_t>& v) {
  return PickleValue(NdArray::fromBytes(io::ScalarType::kInt64, {static_cast<std::int64_t>(v.size())}, v.data(),
                                        v.size() * sizeof(std::int64_t)));
}

void writePickle(const std::string& path, const PickleValue& value) {
  io::writeFileAtomically(path, io::pickleDataset(value));
}

}  // namespace

std::vector<EvaluationSet> readEvaluationPickle(const std::string& path) {
  const Reader r{path};
  const PickleValue top = loadPickle(path);
  if (top.kind() != PickleValue::Kind::List) r.fail("the top level is not a list of sets");
  std::vector<EvaluationSet> sets;
  for (const auto& set_value : top.toList()) {
    const std::string set_name = "set " + std::to_string(sets.size());
    if (!set_value.isDict()) r.fail(set_name + " is not a dict");
    EvaluationSet set;
    for (const auto& item : set_value.toDict().items()) {
      const std::string where = set_name + " element " + std::to_string(set.size());
      if (!item.first.isInt() || item.first.toInt() != static_cast<std::int64_t>(set.size()))
        r.fail(set_name + ": keys are not 0, 1, 2, ... in order");
      if (!item.second.isDict()) r.fail(where + " is not a dict");
      const PickleDict& d = item.second.toDict();
      EvaluationElement e;
      e.query = r.string(r.field(d, "query", where), where + " 'query'");
      e.northing = r.number(r.field(d, "northing", where), where + " 'northing'");
      e.easting = r.number(r.field(d, "easting", where), where + " 'easting'");
      for (const auto& kv : d.items()) {
        if (!kv.first.isInt()) continue;
        const auto m = kv.first.toInt();
        if (m < 0 || m > std::numeric_limits<int>::max()) r.fail(where + " lists neighbours in set " + std::to_string(m));
        e.true_neighbours[static_cast<int>(m)] = r.values<int>(kv.second, where + " neighbours in set " + std::to_string(m));
      }
      set.push_back(std::move(e));
    }
    sets.push_back(std::move(set));
  }
  // Neighbour lists index the database pickle's sets, which this file does not hold: only the sign is checked here.
  for (std::size_t n = 0; n < sets.size(); ++n)
    for (const auto& e : sets[n])
      for (const auto& kv : e.true_neighbours)
        for (int j : kv.second)
          if (j < 0) r.fail("set " + std::to_string(n) + " lists a negative neighbour index");
  return sets;
}

void writeEvaluationPickle(const std::string& path, const std::vector<EvaluationSet>& sets) {
  PickleValue top = PickleValue::list();
  for (const auto& set : sets) {
    PickleValue d = PickleValue::dict();
    for (std::size_t i = 0; i < set.size(); ++i) {
      const EvaluationElement& e = set[i];
      PickleValue elem = PickleValue::dict();
      elem.toDict().set("query", e.query);
      elem.toDict().set("northing", e.northing);
      elem.toDict().set("easting", e.easting);
      for (const auto& kv : e.true_neighbours) {
        PickleValue list = PickleValue::list();
        for (int j : kv.second) list.toList().emplace_back(j);
        elem.toDict().set(kv.first, list);
      }
      d.toDict().set(static_cast<std::int64_t>(i), elem);
    }
    top.toList().push_back(d);
  }
  writePickle(path, top);
}

std::vector<OfficialTrainingTuple> readTrainingPickle(const std::string& path) {
  const Reader r{path};
  const PickleValue top = loadPickle(path);
  if (!top.isDict()) r.fail("the top level is not a dict of TrainingTuples");
  std::vector<OfficialTrainingTuple> tuples;
  for (const auto& item : top.toDict().items()) {
    const std::string where = "tuple " + std::to_string(tuples.size());
    if (!item.first.isInt() || item.first.toInt() != static_cast<std::int64_t>(tuples.size()))
      r.fail("keys are not 0, 1, 2, ... in order");
    if (!item.second.isObject()) r.fail(where + " is not a TrainingTuple");
    const PickleDict& o = item.second.toObject();
    OfficialTrainingTuple t;
    t.id = r.integer(r.field(o, "id", where), where + " id");
    if (t.id != item.first.toInt()) r.fail(where + " has id " + std::to_string(t.id));
    t.timestamp = r.integer(r.field(o, "timestamp", where), where + " timestamp");
    t.rel_scan_filepath = r.string(r.field(o, "rel_scan_filepath", where), where + " rel_scan_filepath");
    t.positives = r.values<std::int64_t>(r.field(o, "positives", where), where + " positives");
    t.non_negatives = r.values<std::int64_t>(r.field(o, "non_negatives", where), where + " non_negatives");
    const auto position = r.values<double>(r.field(o, "position", where), where + " position");
    if (position.size() != 2) r.fail(where + " position does not hold [northing, easting]");
    t.northing = position[0];
    t.easting = position[1];
    tuples.push_back(std::move(t));
  }
  const auto n = static_cast<std::int64_t>(tuples.size());
  for (const auto& t : tuples)
    for (const auto* list : {&t.positives, &t.non_negatives})
      for (std::int64_t j : *list)
        if (j < 0 || j >= n) r.fail("tuple " + std::to_string(t.id) + " refers to tuple " + std::to_string(j) + " of " + std::to_string(n));
  return tuples;
}

void writeTrainingPickle(const std::string& path, const std::vector<OfficialTrainingTuple>& tuples) {
  PickleValue top = PickleValue::dict();
  for (const auto& t : tuples) {
    PickleValue o = PickleValue::object("datasets.base_datasets.TrainingTuple");
    PickleDict& a = o.toObject();
    a.set("id", t.id);
    a.set("timestamp", t.timestamp);
    a.set("rel_scan_filepath", t.rel_scan_filepath);
    a.set("positives", int64Array(t.positives));
    a.set("non_negatives", int64Array(t.non_negatives));
    const double position[2] = {t.northing, t.easting};
    a.set("position", PickleValue(NdArray::fromBytes(io::ScalarType::kFloat64, {2}, position, sizeof position)));
    top.toDict().set(t.id, o);
  }
  writePickle(path, top);
}

std::string resolveDatasetPath(const std::string& root, const std::string& rel) {
  return (root.empty() ? fs::path(rel) : fs::path(root) / rel).lexically_normal().string();
}

std::string relativeToRoot(const std::string& root, const std::string& path) {
  const fs::path r = fs::absolute(root.empty() ? "." : root).lexically_normal();
  const fs::path rel = fs::absolute(path).lexically_normal().lexically_relative(r);
  if (rel.empty() || *rel.begin() == "..")
    throw InvalidInputError("'" + path + "' is not below the dataset root '" + root + "'");
  return rel.string();
}

DatasetManifest manifestFromTrainingPickle(const std::vector<OfficialTrainingTuple>& tuples, const std::string& root,
                                           const std::string& split, TrainingTuples* tuples_out) {
  DatasetManifest m;
  TrainingTuples t;
  for (const auto& tuple : tuples) {
    ManifestEntry e;
    e.file = resolveDatasetPath(root, tuple.rel_scan_filepath);
    e.x = tuple.easting;
    e.y = tuple.northing;
    e.time = static_cast<double>(tuple.timestamp) * 1e-6;
    e.split = split;
    m.entries.push_back(std::move(e));
    t.positives.emplace_back(tuple.positives.begin(), tuple.positives.end());
    t.non_negatives.emplace_back(tuple.non_negatives.begin(), tuple.non_negatives.end());
  }
  if (tuples_out) *tuples_out = std::move(t);
  return m;
}

DatasetManifest manifestFromEvaluationPickle(const std::vector<EvaluationSet>& sets, const std::string& root,
                                             const std::string& split) {
  DatasetManifest m;
  for (std::size_t n = 0; n < sets.size(); ++n)
    for (const auto& e : sets[n]) {
      ManifestEntry entry;
      entry.file = resolveDatasetPath(root, e.query);
      entry.x = e.easting;
      entry.y = e.northing;
      entry.run = std::to_string(n);
      entry.split = split;
      m.entries.push_back(std::move(entry));
    }
  return m;
}

std::vector<OfficialTrainingTuple> trainingPickleFromManifest(const std::vector<ManifestEntry>& entries,
                                                              const TrainingTuples& tuples, const std::string& root) {
  if (tuples.size() != entries.size())
    throw InvalidInputError("training tuples for " + std::to_string(tuples.size()) + " of " +
                            std::to_string(entries.size()) + " entries");
  std::vector<OfficialTrainingTuple> out(entries.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    OfficialTrainingTuple& t = out[i];
    t.id = static_cast<std::int64_t>(i);
    t.timestamp = std::isfinite(entries[i].time) ? std::llround(entries[i].time * 1e6) : 0;
    t.rel_scan_filepath = relativeToRoot(root, entries[i].file);
    t.positives.assign(tuples.positives[i].begin(), tuples.positives[i].end());
    t.non_negatives.assign(tuples.non_negatives[i].begin(), tuples.non_negatives[i].end());
    t.northing = entries[i].y;
    t.easting = entries[i].x;
  }
  return out;
}

void evaluationPicklesFromManifest(const std::vector<ManifestEntry>& database, const std::vector<ManifestEntry>& queries,
                                   double threshold, const std::string& root, std::vector<EvaluationSet>* database_sets,
                                   std::vector<EvaluationSet>* query_sets) {
  if (!(threshold > 0.0)) throw InvalidInputError("the true-positive threshold must be positive");
  std::unordered_map<std::string, std::size_t> set_of_run;
  auto setIndex = [&](const std::string& run) { return set_of_run.emplace(run, set_of_run.size()).first->second; };
  for (const auto& e : database) setIndex(e.run);
  for (const auto& e : queries) setIndex(e.run);
  std::vector<EvaluationSet> db(set_of_run.size()), qs(set_of_run.size());
  auto element = [&](const ManifestEntry& e) {
    EvaluationElement el;
    el.query = relativeToRoot(root, e.file);
    el.northing = e.y;
    el.easting = e.x;
    return el;
  };
  for (const auto& e : database) db[setIndex(e.run)].push_back(element(e));
  for (const auto& e : queries) qs[setIndex(e.run)].push_back(element(e));
  const double r2 = threshold * threshold;
  for (std::size_t n = 0; n < qs.size(); ++n)
    for (auto& q : qs[n])
      for (std::size_t m = 0; m < db.size(); ++m) {
        if (m == n) continue;
        auto& list = q.true_neighbours[static_cast<int>(m)];
        for (std::size_t j = 0; j < db[m].size(); ++j) {
          const double dx = db[m][j].easting - q.easting, dy = db[m][j].northing - q.northing;
          if (dx * dx + dy * dy <= r2) list.push_back(static_cast<int>(j));
        }
      }
  *database_sets = std::move(db);
  *query_sets = std::move(qs);
}

evaluation::NeighbourSets neighbourSetsFromPickles(const std::string& database_pickle, const std::string& query_pickle,
                                                   const std::string& root,
                                                   const std::vector<std::string>& descriptor_names) {
  const auto canonical = [](const std::string& p) { return fs::absolute(p).lexically_normal().string(); };
  std::unordered_map<std::string, std::string> name_of;
  for (const auto& n : descriptor_names) name_of.emplace(canonical(n), n);
  const auto names = [&](const EvaluationSet& set, const std::string& pickle) {
    std::vector<std::string> out;
    for (const auto& e : set) {
      const std::string path = resolveDatasetPath(root, e.query);
      const auto it = name_of.find(canonical(path));
      if (it == name_of.end())
        throw InvalidInputError("'" + pickle + "' names '" + e.query + "' (" + path +
                                "), which no descriptor is named after (descriptor names are the cloud paths given to "
                                "pcl_hfl_describe; pass the folder the pickle paths are relative to as the root)");
      out.push_back(it->second);
    }
    return out;
  };
  evaluation::NeighbourSets loc;
  std::string name = fs::path(database_pickle).filename().string();
  const std::string suffix = "_evaluation_database.pickle";
  loc.location = name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0
                     ? name.substr(0, name.size() - suffix.size())
                     : fs::path(database_pickle).stem().string();
  for (const auto& set : readEvaluationPickle(database_pickle)) loc.database.push_back(names(set, database_pickle));
  for (const auto& set : readEvaluationPickle(query_pickle)) {
    loc.queries.push_back(names(set, query_pickle));
    loc.true_neighbours.emplace_back();
    for (const auto& e : set) loc.true_neighbours.back().push_back(e.true_neighbours);
  }
  return loc;
}

}  // namespace datasets
}  // namespace pcl_hfl
