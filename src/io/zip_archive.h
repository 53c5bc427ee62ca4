// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The zip container of torch.save archives (.pth/.ckpt), read from a private mapping and written as torch writes it:
// every record stored (uncompressed) with its data 64-byte aligned, so tensors can be used in place. No LibTorch.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <ostream>
#include <string>
#include <unordered_map>
#include <vector>

#include "io/mapped_file.h"

namespace pcl_hfl {
namespace io {

/** Reads the records of a zip file. Every record's CRC-32 is verified when it is read (PyTorch's own reader checks
 *  none, so a flipped byte in a tensor would load silently). Records are named relative to the archive's top folder
 *  (torch.save's "<name>/"), as torch's reader takes it from the first entry. */
class ZipArchiveReader {
 public:
  /** Maps \p path (read-only: the directory and compressed records are read through it) and parses the central
   *  directory.
   *  \throws IOError if unreadable, FormatError if it is not a zip file or its directory is corrupt. */
  explicit ZipArchiveReader(const std::string& path);

  const std::string& path() const { return path_; }
  /** "archive/" for torch.save's default name. */
  const std::string& prefix() const { return prefix_; }
  bool has(const std::string& name) const;
  /** Uncompressed size of a record, checked before it is returned, so callers may allocate it: a stored record lies
   *  inside the file, a compressed one claims no more than deflate can expand its bytes to.
   *  \throws FormatError if absent or out of those bounds. */
  std::uint64_t size(const std::string& name) const;
  /** True when the record is stored uncompressed (what torch.save writes). */
  bool isStored(const std::string& name) const;

  /** A record's bytes, inflated when compressed, CRC-checked. \throws FormatError. */
  std::string read(const std::string& name) const;
  /** A stored record's size(name) bytes copied into \p out with pread (not through the mapping: no page of it is
   *  mapped into this process), then CRC-checked. \throws FormatError if absent, compressed, outside the file or
   *  corrupt, IOError if the read fails. */
  void readStoredInto(const std::string& name, void* out) const;

 private:
  struct Entry {
    std::uint32_t crc = 0;
    std::uint16_t method = 0;
    std::uint64_t compressed_size = 0;
    std::uint64_t size = 0;
    std::uint64_t local_header = 0;
  };
  const Entry& entry(const std::string& name) const;
  /** Where a record's data begins, after checking its extent and sizes (see size()). */
  std::uint64_t checkedDataOffset(const std::string& name, const Entry& e) const;
  [[noreturn]] void bad(const std::string& why) const;

  std::string path_;
  std::shared_ptr<const MappedFile> mapping_;
  std::string prefix_;
  std::unordered_map<std::string, Entry> entries_;
};

/** Writes a zip file the way torch.save does: records under "<prefix>", stored, data aligned to 64 bytes by a
 *  padding extra field, then the central directory. Files beyond 4 GiB are refused (no zip64). */
class ZipArchiveWriter {
 public:
  ZipArchiveWriter(std::ostream& out, std::string prefix);
  /** \throws IOError on a write failure or a file beyond 4 GiB. */
  void add(const std::string& name, const void* data, std::size_t size);
  /** Writes the central directory. \throws IOError. */
  void finish();

 private:
  struct Entry {
    std::string name;
    std::uint32_t crc = 0;
    std::uint64_t size = 0;
    std::uint64_t offset = 0;
  };
  void write(const void* data, std::size_t size);

  std::ostream& out_;
  std::string prefix_;
  std::uint64_t position_ = 0;
  std::vector<Entry> entries_;
};

}  // namespace io
}  // namespace pcl_hfl
