// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/descriptor_file.h>

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <sstream>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/limits.h>

#include "io/descriptor_file_codec.h"
#include "io/json_integer.h"
#include "io/model_identity_json.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

namespace {

constexpr char kMagic[8] = {'P', 'H', 'F', 'L', 'D', 'E', 'S', 'C'};
constexpr std::uint32_t kVersion = 1;
constexpr char kPcdMetaTag[] = "# pcl_hfl.desc ";

nlohmann::json parseJson(const std::string& text, const std::string& path) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(path + ": corrupt metadata (" + clipped(e.what(), 100) + ")");
  }
}

std::string encodeBinary(const DescriptorSet& set) {
  const std::string meta = nlohmann::json{{"model", toJson(set.model)}}.dump();
  std::string out;
  out.reserve(64 + meta.size() + set.size() * 32 + set.data.size() * sizeof(float));
  codec::Writer w(out);
  w.bytes(kMagic, sizeof(kMagic));
  w.put<std::uint32_t>(kVersion);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(set.descriptor_size));
  w.put<std::uint64_t>(set.size());
  w.string(meta);
  for (const auto& name : set.names) w.string(name);
  w.bytes(set.data.data(), set.data.size() * sizeof(float));
  w.put<std::uint32_t>(codec::crc32(out.data(), out.size()));
  return out;
}

DescriptorSet decodeBinary(const std::string& bytes, const std::string& path) {
  codec::Reader r(bytes.data(), bytes.size(), path);
  r.take(sizeof(kMagic), "magic");
  const auto version = r.get<std::uint32_t>("version");
  if (version == 0 || version > kVersion)
    throw FormatError(path + ": unsupported .desc version " + std::to_string(version) + " (this build reads 1.." +
                      std::to_string(kVersion) + ")");
  DescriptorSet set;
  const auto dim = r.get<std::uint32_t>("dimension");
  const auto count = r.get<std::uint64_t>("count");
  if (dim == 0 || dim > kMaxDescriptorSize) throw FormatError(path + ": implausible dimension " + std::to_string(dim));
  set.descriptor_size = static_cast<int>(dim);
  const auto meta = parseJson(r.string("metadata"), path);
  if (!meta.contains("model")) throw FormatError(path + ": metadata lacks the model identity");
  set.model = modelIdentityFromJson(meta["model"], path);
  // Each name takes at least 4 bytes: reject absurd counts before allocating for them.
  if (count > r.remaining() / 4) throw FormatError(path + ": truncated file (header claims " + std::to_string(count) +
                                                   " descriptors)");
  set.names.reserve(count);
  for (std::uint64_t i = 0; i < count; ++i) set.names.push_back(r.string("descriptor name"));
  const std::size_t payload = static_cast<std::size_t>(count) * dim * sizeof(float);
  const char* values = r.take(payload, "descriptor payload");
  set.data.resize(static_cast<std::size_t>(count) * dim);
  if (payload > 0) std::memcpy(set.data.data(), values, payload);
  r.get<std::uint32_t>("checksum");
  if (r.remaining() != 0)
    throw FormatError(path + ": " + std::to_string(r.remaining()) + " unexpected bytes after the checksum");
  codec::verifyTrailingCrc(bytes.data(), bytes.size(), path);
  return set;
}

std::string encodePcd(const DescriptorSet& set) {
  const std::string payload(reinterpret_cast<const char*>(set.data.data()), set.data.size() * sizeof(float));
  const nlohmann::json meta{{"version", kVersion},
                            {"dim", set.descriptor_size},
                            {"model", toJson(set.model)},
                            {"names", set.names},
                            {"crc32", codec::crc32(payload.data(), payload.size())}};
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format\n"
    << kPcdMetaTag << meta.dump() << "\n"
    << "VERSION 0.7\nFIELDS descriptor\nSIZE 4\nTYPE F\nCOUNT " << set.descriptor_size << "\nWIDTH " << set.size()
    << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << set.size() << "\nDATA binary\n";
  return h.str() + payload;
}

bool startsWith(const std::string& s, const std::string& prefix) { return s.compare(0, prefix.size(), prefix) == 0; }

// A descriptor cloud pcl::io::savePCDFile wrote (no pcl_hfl metadata): names are the path (one point) or
// "<path>#<i>", the model is the one the caller vouches for.
DescriptorSet decodePlainPcd(const std::string& bytes, std::size_t pos, const std::string& path,
                             const std::string& fields, const std::string& size, const std::string& type,
                             const std::string& count, const std::string& points, const std::string& data,
                             const ModelIdentity& model) {
  std::size_t n = 0, d = 0;
  try {
    d = std::stoul(count);
    n = std::stoul(points);
  } catch (const std::exception&) {
    throw FormatError(path + ": PCD header has a bad COUNT or POINTS");
  }
  if (fields != "descriptor" || size != "4" || type != "F" || d == 0 || d > (1u << 20) ||
      (data != "ascii" && data != "binary"))
    throw FormatError(path + ": not a descriptor cloud (expected FIELDS descriptor, SIZE 4, TYPE F, DATA ascii or "
                             "binary; binary_compressed is not read)");
  DescriptorSet set;
  set.descriptor_size = static_cast<int>(d);
  set.model = model;
  if (data == "binary") {
    if (n > (bytes.size() - pos) / (d * sizeof(float)) || bytes.size() - pos != n * d * sizeof(float))
      throw FormatError(path + ": payload does not hold the " + points + " points of its header");
    set.data.resize(n * d);
    std::memcpy(set.data.data(), bytes.data() + pos, n * d * sizeof(float));
  } else {
    if (n > bytes.size() - pos) throw FormatError(path + ": header claims " + points + " points, the file is shorter");
    std::istringstream in(bytes.substr(pos));
    set.data.reserve(n * d);
    std::string line;
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::getline(in, line)) throw FormatError(path + ": " + std::to_string(i) + " of " + points + " points");
      std::istringstream ls(line);
      float v;
      std::size_t got = 0;
      while (ls >> v) {
        set.data.push_back(v);
        ++got;
      }
      if (got != d || !ls.eof())
        throw FormatError(path + ": point " + std::to_string(i) + " has " + std::to_string(got) + " values, COUNT says " +
                          count);
    }
  }
  for (std::size_t i = 0; i < n; ++i) set.names.push_back(n == 1 ? path : path + "#" + std::to_string(i));
  return set;
}

DescriptorSet decodePcd(const std::string& bytes, const std::string& path, const DescriptorReadOptions& options) {
  std::size_t pos = 0;
  nlohmann::json meta;
  std::string fields, size, type, count, points, data;
  while (data.empty()) {
    const std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) throw FormatError(path + ": truncated PCD header");
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (startsWith(line, kPcdMetaTag)) {
      meta = parseJson(line.substr(sizeof(kPcdMetaTag) - 1), path);
      continue;
    }
    std::istringstream ls(line);
    std::string key, value;
    ls >> key;
    std::getline(ls >> std::ws, value);
    if (key == "FIELDS") fields = value;
    else if (key == "SIZE") size = value;
    else if (key == "TYPE") type = value;
    else if (key == "COUNT") count = value;
    else if (key == "POINTS") points = value;
    else if (key == "DATA") data = value;
  }
  if (meta.is_null()) {
    if (options.assume_model)
      return decodePlainPcd(bytes, pos, path, fields, size, type, count, points, data, *options.assume_model);
    throw FormatError(path + ": PCD without pcl_hfl descriptor metadata: model unknown (assume one with "
                             "--assume-model REF, or write the cloud with io::writeDescriptorFile in PCD format)");
  }
  DescriptorSet set;
  std::uint32_t crc = 0;
  try {
    const std::string where = path + ": pcl_hfl.desc metadata";
    if (jsonInteger<std::uint32_t>(meta, "version", where) > kVersion)
      throw FormatError(path + ": unsupported pcl_hfl.desc version " + meta["version"].dump());
    set.descriptor_size = jsonInteger<int>(meta, "dim", where);
    set.names = meta.at("names").get<std::vector<std::string>>();
    crc = jsonInteger<std::uint32_t>(meta, "crc32", where);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(path + ": bad pcl_hfl.desc metadata (" + clipped(e.what(), 100) + ")");
  }
  set.model = modelIdentityFromJson(meta.at("model"), path);
  if (fields != "descriptor" || size != "4" || type != "F" || count != std::to_string(set.descriptor_size) ||
      points != std::to_string(set.size()) || data != "binary")
    throw FormatError(path + ": PCD layout does not match its pcl_hfl metadata (expected FIELDS descriptor, SIZE 4, "
                             "TYPE F, COUNT " + std::to_string(set.descriptor_size) + ", POINTS " + std::to_string(set.size()) +
                      ", DATA binary)");
  const std::size_t payload = set.size() * static_cast<std::size_t>(set.descriptor_size) * sizeof(float);
  if (bytes.size() - pos < payload)
    throw FormatError(path + ": truncated file (payload needs " + std::to_string(payload) + " bytes, " +
                      std::to_string(bytes.size() - pos) + " present)");
  if (bytes.size() - pos > payload) throw FormatError(path + ": unexpected bytes after the PCD payload");
  if (!codec::checksumMatches(codec::crc32(bytes.data() + pos, payload), crc)) throw FormatError(path + ": checksum mismatch (file is corrupt)");
  set.data.resize(set.size() * static_cast<std::size_t>(set.descriptor_size));
  if (payload > 0) std::memcpy(set.data.data(), bytes.data() + pos, payload);
  return set;
}

}  // namespace

void DescriptorSet::append(const std::string& name, const float* values) {
  if (descriptor_size <= 0) throw InvalidInputError("DescriptorSet::append: descriptor size not set");
  names.push_back(name);
  data.insert(data.end(), values, values + descriptor_size);
}

void DescriptorSet::append(const DescriptorSet& other) {
  // A set whose size (and so identity) is set only takes compatible descriptors, even while it is empty.
  std::string reason;
  if (descriptor_size > 0 && !isCompatible(*this, other, &reason)) throw InvalidInputError(reason);
  if (descriptor_size <= 0) {
    descriptor_size = other.descriptor_size;
    model = other.model;
  }
  names.insert(names.end(), other.names.begin(), other.names.end());
  data.insert(data.end(), other.data.begin(), other.data.end());
}

void DescriptorSet::validate() const {
  if (descriptor_size <= 0 || static_cast<std::uint32_t>(descriptor_size) > kMaxDescriptorSize)
    throw InvalidInputError("descriptor set has descriptor size " + std::to_string(descriptor_size) + " (1.." +
                            std::to_string(kMaxDescriptorSize) + ")");
  if (names.size() > kMaxDescriptors)
    throw InvalidInputError(std::to_string(names.size()) + " descriptors, more than one file holds (" +
                            std::to_string(kMaxDescriptors) + ")");
  if (data.size() != names.size() * static_cast<std::size_t>(descriptor_size))
    throw InvalidInputError("descriptor set has " + std::to_string(data.size()) + " values for " +
                            std::to_string(names.size()) + " names of size " + std::to_string(descriptor_size));
  std::unordered_set<std::string> seen;
  seen.reserve(names.size());
  for (std::size_t i = 0; i < names.size(); ++i) {
    validateDescriptorName(names[i]);
    if (!seen.insert(names[i]).second) throw InvalidInputError("duplicate descriptor name '" + clipped(names[i]) + "'");
    validateDescriptorValues(row(i), static_cast<std::size_t>(descriptor_size), names[i]);
  }
}

void validateDescriptorName(const std::string& name) {
  if (name.empty()) throw InvalidInputError("empty descriptor name");
  if (name.size() > kMaxNameBytes)
    throw InvalidInputError("descriptor name '" + clipped(name) + "' is " + std::to_string(name.size()) +
                            " bytes long (at most " + std::to_string(kMaxNameBytes) + ")");
  const auto refuse = [&name](std::size_t at, const char* why) {
    char byte[8];
    std::snprintf(byte, sizeof(byte), "0x%02x", static_cast<unsigned char>(name[at]));
    throw InvalidInputError("descriptor name '" + clipped(name) + "' holds " + why + " " + byte + " at byte " +
                            std::to_string(at));
  };
  // UTF-8 as RFC 3629 defines it (what JSON writers accept): no overlong forms, surrogates or code points > U+10FFFF.
  for (std::size_t i = 0; i < name.size();) {
    const auto c = static_cast<unsigned char>(name[i]);
    if (c < 0x20 || c == 0x7f) refuse(i, "the control character");
    std::size_t len = 1;
    unsigned char lo = 0x80, hi = 0xbf;  // the range of the second byte
    if (c >= 0xc2 && c <= 0xdf) len = 2;
    else if (c >= 0xe0 && c <= 0xef) len = 3, lo = c == 0xe0 ? 0xa0 : 0x80, hi = c == 0xed ? 0x9f : 0xbf;
    else if (c >= 0xf0 && c <= 0xf4) len = 4, lo = c == 0xf0 ? 0x90 : 0x80, hi = c == 0xf4 ? 0x8f : 0xbf;
    else if (c >= 0x80) refuse(i, "the invalid UTF-8 byte");
    if (len > name.size() - i) refuse(i, "a truncated UTF-8 sequence at");
    for (std::size_t k = 1; k < len; ++k) {
      const auto b = static_cast<unsigned char>(name[i + k]);
      if (b < (k == 1 ? lo : 0x80) || b > (k == 1 ? hi : 0xbf)) refuse(i + k, "the invalid UTF-8 byte");
    }
    i += len;
  }
}

void validateDescriptorValues(const float* values, std::size_t size, const std::string& name) {
  for (std::size_t d = 0; d < size; ++d)
    if (!std::isfinite(values[d]))
      throw InvalidInputError("descriptor '" + clipped(name) + "' holds " + (std::isnan(values[d]) ? "NaN" : "an infinite value") +
                              " at index " + std::to_string(d));
}

bool isCompatible(const DescriptorSet& a, const DescriptorSet& b, std::string* reason) {
  if (a.descriptor_size != b.descriptor_size) {
    if (reason) *reason = "dimension mismatch: " + std::to_string(a.descriptor_size) + " vs " + std::to_string(b.descriptor_size);
    return false;
  }
  if (a.model != b.model) {
    if (reason) *reason = "model mismatch: [" + a.model.toString() + "] vs [" + b.model.toString() + "]";
    return false;
  }
  return true;
}

DescriptorFileFormat parseDescriptorFileFormat(const std::string& name) {
  if (name == "desc" || name == "binary") return DescriptorFileFormat::kBinary;
  if (name == "text") return DescriptorFileFormat::kText;
  if (name == "pcd") return DescriptorFileFormat::kPcd;
  throw InvalidInputError("unknown descriptor format '" + name + "' (use desc, text or pcd)");
}

std::string encodeDescriptorFile(const DescriptorSet& set, DescriptorFileFormat format) {
  set.validate();
  switch (format) {
    case DescriptorFileFormat::kBinary:
      return encodeBinary(set);
    case DescriptorFileFormat::kPcd:
      return encodePcd(set);
    case DescriptorFileFormat::kText: {
      std::ostringstream out;
      writeDescriptorText(out, set);
      return out.str();
    }
  }
  throw InvalidInputError("unknown descriptor format");
}

DescriptorSet decodeDescriptorFile(const std::string& bytes, const std::string& path,
                                   const DescriptorReadOptions& options) {
  return guardReader(path, [&] {
    DescriptorSet set;
    if (bytes.size() >= sizeof(kMagic) && bytes.compare(0, sizeof(kMagic), kMagic, sizeof(kMagic)) == 0)
      set = decodeBinary(bytes, path);
    else if (startsWith(bytes, "# .PCD") || startsWith(bytes, "VERSION") || startsWith(bytes, kPcdMetaTag))
      set = decodePcd(bytes, path, options);
    else if (bytes.empty())
      throw FormatError(path + ": empty file, not a descriptor file");
    else if (bytes.size() < sizeof(kMagic) && bytes.compare(0, bytes.size(), kMagic, bytes.size()) == 0)
      throw FormatError(path + ": truncated file (inside the magic)");
    else
      throw FormatError(path + ": not a pcl_hfl descriptor file (neither the .desc magic nor a PCD header)");
    try {  // a reader refuses what a writer would refuse
      set.validate();
    } catch (const InvalidInputError& e) {
      throw FormatError(path + ": " + e.what());
    }
    return set;
  });
}

DescriptorSet readDescriptorFile(const std::string& path, const DescriptorReadOptions& options) {
  return decodeDescriptorFile(readFile(path), path, options);
}

DescriptorSet readDescriptorFiles(const std::vector<std::string>& paths, const DescriptorReadOptions& options) {
  DescriptorSet all;
  for (const auto& path : paths) {
    DescriptorSet set = readDescriptorFile(path, options);
    std::string reason;
    if (!all.empty() && !isCompatible(all, set, &reason))
      throw InvalidInputError(path + ": " + reason + " (with '" + paths.front() + "')");
    all.append(set);
  }
  return all;
}

void writeDescriptorFile(const std::string& path, const DescriptorSet& set, DescriptorFileFormat format) {
  std::string bytes;
  try {
    bytes = encodeDescriptorFile(set, format);
  } catch (const InvalidInputError& e) {
    throw InvalidInputError("not writing '" + path + "': " + e.what());
  }
  writeFileAtomically(path, bytes);
}

void writeDescriptorText(std::ostream& out, const DescriptorSet& set) {
  set.validate();
  char buf[32];
  std::string line;
  for (std::size_t i = 0; i < set.size(); ++i) {
    line = set.names[i];
    const float* v = set.row(i);
    for (int d = 0; d < set.descriptor_size; ++d) {
      std::snprintf(buf, sizeof(buf), " %.9g", static_cast<double>(v[d]));
      line += buf;
    }
    line += '\n';
    out << line;
  }
}

}  // namespace io
}  // namespace pcl_hfl
