// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file descriptor_file.h Named global descriptors with the identity of the model that made them, and the `.desc`
 *  file (binary, or a PCD of GlobalDescriptorSignature256 carrying the same metadata). Format: docs/descriptor_format.md
 *  PCL-free: descriptor_cloud.h converts to and from PCL clouds. */
#include <cstddef>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/model_identity.h>

namespace pcl_hfl {
namespace io {

/** A set of named descriptors of one dimension from one model. `data` is row-major, size() x descriptor_size. */
struct DescriptorSet {
  using Ptr = std::shared_ptr<DescriptorSet>;
  using ConstPtr = std::shared_ptr<const DescriptorSet>;

  int descriptor_size = 0;
  ModelIdentity model;
  std::vector<std::string> names;
  std::vector<float> data;

  std::size_t size() const { return names.size(); }
  bool empty() const { return names.empty(); }
  const float* row(std::size_t i) const { return data.data() + i * static_cast<std::size_t>(descriptor_size); }
  /** Append one descriptor of `descriptor_size` values. */
  void append(const std::string& name, const float* values);
  /** Append all of `other`. \throws InvalidInputError when it is not compatible (model or dimension). */
  void append(const DescriptorSet& other);
  /** What every writer and reader of descriptors insists on. \throws InvalidInputError for a descriptor size outside
   *  1..kMaxDescriptorSize, more than kMaxDescriptors descriptors, data.size() != size() * descriptor_size, a name
   *  that validateDescriptorName refuses or that repeats, or a NaN/infinite value. */
  void validate() const;
};

/** \throws InvalidInputError unless \p name is 1..kMaxNameBytes bytes of UTF-8 without control characters
 *  (<pcl_hfl/limits.h>): a name is one field of a TSV row, a CSV line and a JSON string. */
void validateDescriptorName(const std::string& name);

/** \throws InvalidInputError naming \p name when one of the \p size values is NaN or infinite. */
void validateDescriptorValues(const float* values, std::size_t size, const std::string& name);

/** True when `a` and `b` have the same dimension and model identity; otherwise `reason` (if given) says why. */
bool isCompatible(const DescriptorSet& a, const DescriptorSet& b, std::string* reason = nullptr);

/** The on-disk forms of a descriptor set. */
enum class DescriptorFileFormat {
  kBinary,  ///< the versioned `.desc` binary file (checksummed)
  kText,    ///< one line per descriptor: name then the values, "%.9g", space separated (export only)
  kPcd,     ///< binary PCD of GlobalDescriptorSignature256; metadata in a "# pcl_hfl.desc {json}" comment line
};

/** "desc"/"binary", "text", "pcd". \throws InvalidInputError for anything else. */
DescriptorFileFormat parseDescriptorFileFormat(const std::string& name);

struct DescriptorReadOptions {
  /** Accept descriptor clouds without pcl_hfl metadata (what pcl::io::savePCDFile writes, ascii or binary) as made
   *  by this model. Off by default: descriptors of unknown origin must not mix with others silently. */
  std::optional<ModelIdentity> assume_model;
};

/** Reads a binary `.desc` or a pcl_hfl PCD descriptor file (detected from the content).
 *  \throws IOError (unreadable), FormatError (truncated, corrupt, foreign or unsupported version), naming the file. */
DescriptorSet readDescriptorFile(const std::string& path, const DescriptorReadOptions& options = {});

/** Reads several files into one set. \throws InvalidInputError (naming the file) when they mix models or dims. */
DescriptorSet readDescriptorFiles(const std::vector<std::string>& paths, const DescriptorReadOptions& options = {});

/** Atomically writes `set` in the given format (a PCD with descriptor_size != 256 is valid but is not a
 *  GlobalDescriptorSignature256 cloud). \throws InvalidInputError (inconsistent set), IOError. */
void writeDescriptorFile(const std::string& path, const DescriptorSet& set,
                         DescriptorFileFormat format = DescriptorFileFormat::kBinary);

/** The text export, to any stream. */
void writeDescriptorText(std::ostream& out, const DescriptorSet& set);

/** In-memory encode/decode of the binary and PCD forms (`path` names the source in errors). */
std::string encodeDescriptorFile(const DescriptorSet& set, DescriptorFileFormat format);
DescriptorSet decodeDescriptorFile(const std::string& bytes, const std::string& path,
                                   const DescriptorReadOptions& options = {});

}  // namespace io
}  // namespace pcl_hfl
