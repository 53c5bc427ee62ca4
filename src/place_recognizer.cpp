#include <pcl_hfl/place_recognizer.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/model_identity_json.h"
#include "model/model_source_json.h"
#include "retrieval/index_params_json.h"

namespace pcl_hfl {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr char kFormatName[] = "pcl_hfl.place_recognizer";
constexpr int kFormatVersion = 1;
constexpr char kCurrentLink[] = "current";
constexpr char kGenerationPrefix[] = "map-";

void validateConfig(const PlaceRecognizer::Config& c) {
  if (c.batch_size < 1) throw InvalidInputError("PlaceRecognizer: batch_size must be >= 1, got " + std::to_string(c.batch_size));
  if (c.exclude_recent < 0)
    throw InvalidInputError("PlaceRecognizer: exclude_recent must be >= 0, got " + std::to_string(c.exclude_recent));
  if (c.top_k < 1) throw InvalidInputError("PlaceRecognizer: top_k must be >= 1, got " + std::to_string(c.top_k));
  if (std::isnan(c.max_distance)) throw InvalidInputError("PlaceRecognizer: max_distance is NaN");
}

// Names end up in CSV and TSV files (positions.csv, pcl_hfl_query reports).
void validateName(const std::string& name) {
  if (name.find_first_of(",\t\r\n") != std::string::npos)
    throw InvalidInputError("scan name '" + name + "' contains a comma, tab or line break");
}

json configToJson(const PlaceRecognizer::Config& c) {
  json out = {{"model", toJson(c.model)}, {"index", retrieval::toJson(c.index)}, {"batch_size", c.batch_size},
              {"exclude_recent", c.exclude_recent}, {"top_k", c.top_k}};
  // JSON has no infinity: "no threshold" is stored as null.
  out["max_distance"] = std::isfinite(c.max_distance) ? json(c.max_distance) : json(nullptr);
  return out;
}

PlaceRecognizer::Config configFromJson(const json& j) {
  PlaceRecognizer::Config c;
  c.model = modelSourceFromJson(j.at("model"));
  c.index = retrieval::indexParamsFromJson(j.at("index"));
  c.batch_size = j.at("batch_size").get<int>();
  c.exclude_recent = j.at("exclude_recent").get<int>();
  c.top_k = j.at("top_k").get<int>();
  const json& d = j.at("max_distance");
  c.max_distance = d.is_null() ? std::numeric_limits<float>::infinity() : d.get<float>();
  return c;
}

// The map's metadata file, checked for format and version.
json readManifest(const std::string& dir) {
  const std::string path = (fs::path(dir) / kCurrentLink / "recognizer.json").string();
  const std::string text = io::readFile(path);  // IOError naming the file when the map is absent
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw FormatError(path + ": corrupt map metadata (" + e.what() + ")");
  }
  if (!j.is_object() || j.value("format", "") != kFormatName)
    throw FormatError(path + ": not a pcl_hfl place-recognizer map");
  if (j.value("version", 0) != kFormatVersion)
    throw FormatError(path + ": unsupported map version " + j.value("version", json()).dump() + " (this build reads " +
                      std::to_string(kFormatVersion) + ")");
  return j;
}

std::string uniqueGenerationName() {
  static std::atomic<unsigned> counter{0};
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch()).count();
  std::ostringstream s;
  s << kGenerationPrefix << std::hex << ns << '-' << std::dec << ::getpid() << '-' << counter++;
  return s.str();
}

std::string positionsCsv(const retrieval::DescriptorIndex& index) {
  std::ostringstream s;
  s.precision(17);
  s << "name,x,y,z\n";
  for (std::size_t i = 0; i < index.size(); ++i)
    if (const auto p = index.getPosition(i)) {
      s << index.getName(i) << ',' << p->x << ',' << p->y << ',';
      if (p->has_z) s << p->z;
      s << '\n';
    }
  return s.str();
}

}  // namespace

struct PlaceRecognizer::Impl {
  Config config;
  LoadedModel loaded;
  std::unique_ptr<DescriptorPipeline> pipeline;
  retrieval::DescriptorIndex index;

  std::string nameFor(const std::string& name, std::size_t id) const {
    const std::string n = name.empty() ? "scan" + std::to_string(id) : name;
    validateName(n);
    return n;
  }

  io::DescriptorSet emptySet() const {
    io::DescriptorSet set;
    set.descriptor_size = pipeline->getDescriptorSize();
    set.model = loaded.identity;
    return set;
  }
};

PlaceRecognizer::PlaceRecognizer(const Config& config) : impl_(std::make_unique<Impl>()) {
  validateConfig(config);
  Impl& m = *impl_;
  m.config = config;
  m.loaded = loadModel(config.model);
  m.pipeline = std::make_unique<DescriptorPipeline>(m.loaded.model);
  m.pipeline->setPreprocessing(m.loaded.preprocessing);
  m.index = retrieval::DescriptorIndex(m.pipeline->getDescriptorSize(), m.loaded.identity);
  m.index.setParams(config.index);
}

PlaceRecognizer::~PlaceRecognizer() = default;
PlaceRecognizer::PlaceRecognizer(PlaceRecognizer&&) noexcept = default;
PlaceRecognizer& PlaceRecognizer::operator=(PlaceRecognizer&&) noexcept = default;

const PlaceRecognizer::Config& PlaceRecognizer::getConfig() const { return impl_->config; }

void PlaceRecognizer::setConfig(const Config& config) {
  validateConfig(config);
  impl_->index.setParams(config.index);
  const ModelSource model = impl_->config.model;
  impl_->config = config;
  impl_->config.model = model;
}

const io::ModelIdentity& PlaceRecognizer::getModelIdentity() const { return impl_->loaded.identity; }
int PlaceRecognizer::getDescriptorSize() const { return impl_->pipeline->getDescriptorSize(); }

std::vector<float> PlaceRecognizer::describe(const PointMatrix& points) const {
  return impl_->pipeline->describeBatch({impl_->pipeline->prepare(points)});
}

std::size_t PlaceRecognizer::addScan(const PointMatrix& points, const std::optional<retrieval::Position>& position,
                                     const std::string& name) {
  return addDescriptor(describe(points), position, name);
}

std::vector<std::size_t> PlaceRecognizer::addScans(const std::vector<PointMatrix>& clouds,
                                                   const std::vector<std::string>& names) {
  Impl& m = *impl_;
  if (!names.empty() && names.size() != clouds.size())
    throw InvalidInputError("addScans: " + std::to_string(names.size()) + " names for " +
                            std::to_string(clouds.size()) + " clouds");
  std::vector<PointMatrix> prepared;
  prepared.reserve(clouds.size());
  for (std::size_t i = 0; i < clouds.size(); ++i) {
    try {
      prepared.push_back(m.pipeline->prepare(clouds[i]));
    } catch (const InvalidInputError& e) {
      throw InvalidInputError("addScans: cloud " + std::to_string(i) + ": " + e.what());
    }
  }
  io::DescriptorSet set = m.emptySet();
  const std::size_t first = m.index.size();
  for (std::size_t i = 0; i < clouds.size(); ++i) set.names.push_back(m.nameFor(names.empty() ? "" : names[i], first + i));
  set.data = m.pipeline->describe(prepared, m.config.batch_size);
  m.index.add(set);  // all or nothing (duplicate names)
  std::vector<std::size_t> ids(clouds.size());
  for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = first + i;
  return ids;
}

std::size_t PlaceRecognizer::addDescriptor(const std::vector<float>& descriptor,
                                           const std::optional<retrieval::Position>& position,
                                           const std::string& name) {
  Impl& m = *impl_;
  if (static_cast<int>(descriptor.size()) != getDescriptorSize())
    throw InvalidInputError("descriptor has " + std::to_string(descriptor.size()) + " values, the model gives " +
                            std::to_string(getDescriptorSize()));
  const std::size_t id = m.index.size();
  io::DescriptorSet set = m.emptySet();
  set.append(m.nameFor(name, id), descriptor.data());
  m.index.add(set);
  if (position) m.index.setPosition(id, *position);
  return id;
}

std::vector<PlaceRecognizer::Match> PlaceRecognizer::query(const PointMatrix& points, int k) const {
  return queryDescriptor(describe(points), k);
}

std::vector<PlaceRecognizer::Match> PlaceRecognizer::queryDescriptor(const std::vector<float>& descriptor,
                                                                     int k) const {
  const Impl& m = *impl_;
  if (static_cast<int>(descriptor.size()) != getDescriptorSize())
    throw InvalidInputError("query descriptor has " + std::to_string(descriptor.size()) + " values, the model gives " +
                            std::to_string(getDescriptorSize()));
  if (k <= 0) k = m.config.top_k;
  const std::size_t excluded = static_cast<std::size_t>(m.config.exclude_recent);
  if (m.index.size() <= excluded) return {};
  const std::size_t candidates = m.index.size() - excluded;
  // The excluded rows may all rank first: ask for enough that k candidates survive the filter.
  const int wanted = static_cast<int>(std::min<std::size_t>(m.index.size(), static_cast<std::size_t>(k) + excluded));
  std::vector<Match> out;
  for (const auto& r : m.index.search(descriptor.data(), wanted)) {
    if (r.id >= candidates) continue;
    if (!(r.distance <= m.config.max_distance) || static_cast<int>(out.size()) == k) break;
    out.push_back({r.id, m.index.getName(r.id), r.distance, m.index.getPosition(r.id)});
  }
  return out;
}

std::size_t PlaceRecognizer::size() const { return impl_->index.size(); }
const std::string& PlaceRecognizer::getName(std::size_t id) const { return impl_->index.getName(id); }
std::optional<std::size_t> PlaceRecognizer::find(const std::string& name) const { return impl_->index.find(name); }
std::optional<retrieval::Position> PlaceRecognizer::getPosition(std::size_t id) const {
  return impl_->index.getPosition(id);
}
void PlaceRecognizer::setPosition(std::size_t id, const retrieval::Position& position) {
  if (id >= size()) throw InvalidInputError("scan id " + std::to_string(id) + " out of range (" + std::to_string(size()) + " scans)");
  impl_->index.setPosition(id, position);
}
const retrieval::DescriptorIndex& PlaceRecognizer::getIndex() const { return impl_->index; }

void PlaceRecognizer::save(const std::string& dir) const {
  const Impl& m = *impl_;
  const fs::path root(dir);
  std::error_code ec;
  fs::create_directories(root, ec);
  if (ec) throw IOError("cannot create map directory '" + dir + "': " + ec.message());
  const fs::path link = root / kCurrentLink;
  if (fs::exists(fs::symlink_status(link)) && !fs::is_symlink(fs::symlink_status(link)))
    throw IOError("'" + link.string() + "' exists and is not a map link; refusing to replace it");
  const std::string generation = uniqueGenerationName();
  const fs::path gen = root / generation;
  fs::create_directory(gen, ec);
  if (ec) throw IOError("cannot create '" + gen.string() + "': " + ec.message());
  try {
    io::DescriptorSet all = m.emptySet();
    for (std::size_t i = 0; i < m.index.size(); ++i) all.append(m.index.getName(i), m.index.getDescriptor(i));
    io::writeDescriptorFile((gen / "descriptors.desc").string(), all);
    m.index.save((gen / "index.hfli").string());
    io::writeFileAtomically((gen / "positions.csv").string(), positionsCsv(m.index));
    const json manifest = {{"format", kFormatName}, {"version", kFormatVersion},
                           {"scans", m.index.size()}, {"dimension", getDescriptorSize()},
                           {"model_identity", io::toJson(m.loaded.identity)}, {"config", configToJson(m.config)}};
    io::writeFileAtomically((gen / "recognizer.json").string(), manifest.dump(2) + "\n");
    // The switch: a relative symlink renamed over the old one (rename is atomic, replacing a symlink is not).
    const fs::path tmp_link = root / (std::string(kCurrentLink) + ".tmp." + std::to_string(::getpid()));
    fs::remove(tmp_link, ec);
    fs::create_symlink(generation, tmp_link, ec);
    if (ec) throw IOError("cannot create '" + tmp_link.string() + "': " + ec.message());
    if (std::rename(tmp_link.c_str(), link.c_str()) != 0) {
      const std::string reason = std::strerror(errno);
      fs::remove(tmp_link, ec);
      throw IOError("cannot switch '" + link.string() + "' to the new map: " + reason);
    }
  } catch (...) {
    fs::remove_all(gen, ec);
    throw;
  }
  // Older generations (and those of killed saves) are no longer reachable.
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (name != generation && name.rfind(kGenerationPrefix, 0) == 0 && entry.is_directory(ec))
      fs::remove_all(entry.path(), ec);
  }
}

void PlaceRecognizer::load(const std::string& dir) {
  Impl& m = *impl_;
  const json manifest = readManifest(dir);
  const std::string where = (fs::path(dir) / kCurrentLink).string();
  retrieval::DescriptorIndex index = retrieval::DescriptorIndex::load((fs::path(where) / "index.hfli").string());
  if (index.getModel() != m.loaded.identity)
    throw ModelError("map '" + dir + "' was made by another model [" + index.getModel().toString() +
                     "]; this recognizer uses [" + m.loaded.identity.toString() + "]");
  std::size_t scans = 0;
  try {
    scans = manifest.at("scans").get<std::size_t>();
  } catch (const json::exception& e) {
    throw FormatError(where + "/recognizer.json: " + e.what());
  }
  if (index.size() != scans || (index.size() > 0 && index.getDescriptorSize() != getDescriptorSize()))
    throw FormatError(where + ": inconsistent map (index.hfli holds " + std::to_string(index.size()) + " scans of " +
                      std::to_string(index.getDescriptorSize()) + " values, recognizer.json says " + std::to_string(scans) +
                      " of " + std::to_string(getDescriptorSize()) + ")");
  index.setParams(m.config.index);
  m.index = std::move(index);
}

PlaceRecognizer::Config PlaceRecognizer::loadConfig(const std::string& dir) {
  const json manifest = readManifest(dir);
  try {
    Config c = configFromJson(manifest.at("config"));
    validateConfig(c);
    return c;
  } catch (const json::exception& e) {
    throw FormatError((fs::path(dir) / kCurrentLink / "recognizer.json").string() + ": bad config (" + e.what() + ")");
  } catch (const InvalidInputError& e) {
    throw FormatError((fs::path(dir) / kCurrentLink / "recognizer.json").string() + ": bad config (" + e.what() + ")");
  }
}

}  // namespace pcl_hfl
