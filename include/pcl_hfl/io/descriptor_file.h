#pragma once
/** \file descriptor_file.h Named global descriptors with the identity of the model that made them, and the `.desc`
 *  file (binary, or a PCD of GlobalDescriptorSignature256 carrying the same metadata). Format: docs/descriptor_format.md */
#include <cstddef>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include <pcl/point_cloud.h>

#include <pcl_hfl/point_types.h>

namespace pcl_hfl {
namespace io {

/** Which model (and input pipeline) produced a descriptor. Descriptors are comparable only when all fields agree. */
struct ModelIdentity {
  std::string preset;         ///< preset name (e.g. "cswp"), empty for a custom configuration
  std::string config_hash;    ///< digest of the model configuration
  std::string weights_hash;   ///< digest of the weights file
  std::string preprocessing;  ///< the preprocessing used, e.g. "normalise=bbox;coords=cartesian;depth=7"

  bool operator==(const ModelIdentity& o) const {
    return preset == o.preset && config_hash == o.config_hash && weights_hash == o.weights_hash &&
           preprocessing == o.preprocessing;
  }
  bool operator!=(const ModelIdentity& o) const { return !(*this == o); }
  /** One line for error messages: "preset=cswp config=ab12.. weights=cd34.. preprocessing=..". */
  std::string toString() const;
};

/** A set of named descriptors of one dimension from one model. `data` is row-major, size() x dim. */
struct DescriptorSet {
  using Ptr = std::shared_ptr<DescriptorSet>;
  using ConstPtr = std::shared_ptr<const DescriptorSet>;

  int dim = 0;
  ModelIdentity model;
  std::vector<std::string> names;
  std::vector<float> data;

  std::size_t size() const { return names.size(); }
  bool empty() const { return names.empty(); }
  const float* row(std::size_t i) const { return data.data() + i * static_cast<std::size_t>(dim); }
  /** Append one descriptor of `dim` values. */
  void append(const std::string& name, const float* values);
  /** Append all of `other`. \throws InvalidInputError when it is not compatible (model or dimension). */
  void append(const DescriptorSet& other);
  /** \throws InvalidInputError when dim <= 0 or data.size() != size() * dim. */
  void validate() const;
};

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

/** Reads a binary `.desc` or a pcl_hfl PCD descriptor file (detected from the content).
 *  \throws IOError (unreadable), FormatError (truncated, corrupt, foreign or unsupported version), naming the file. */
DescriptorSet readDescriptorFile(const std::string& path);

/** Reads several files into one set. \throws InvalidInputError (naming the file) when they mix models or dims. */
DescriptorSet readDescriptorFiles(const std::vector<std::string>& paths);

/** Atomically writes `set` in the given format (a PCD with dim != 256 is valid but is not a
 *  GlobalDescriptorSignature256 cloud). \throws InvalidInputError (inconsistent set), IOError. */
void writeDescriptorFile(const std::string& path, const DescriptorSet& set,
                         DescriptorFileFormat format = DescriptorFileFormat::kBinary);

/** The text export, to any stream. */
void writeDescriptorText(std::ostream& out, const DescriptorSet& set);

/** In-memory encode/decode of the binary and PCD forms (`path` names the source in errors). */
std::string encodeDescriptorFile(const DescriptorSet& set, DescriptorFileFormat format);
DescriptorSet decodeDescriptorFile(const std::string& bytes, const std::string& path);

/** One point per descriptor. \throws InvalidInputError unless dim == 256. */
pcl::PointCloud<GlobalDescriptorSignature256> toPointCloud(const DescriptorSet& set);

}  // namespace io
}  // namespace pcl_hfl
