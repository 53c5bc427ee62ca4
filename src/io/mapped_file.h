// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Private memory mapping of a whole file. Lets large indexes be parsed in place and their float32 rows stay in the
// page cache instead of the heap (int8 mode keeps only the codes resident; docs/retrieval.md), and zip directories be
// parsed without reading the whole archive.
#include <cstddef>
#include <string>

namespace pcl_hfl {
namespace io {

class MappedFile {
 public:
  /** Maps \p path read-only. \throws IOError naming the file. An empty file maps to data() == nullptr, size() == 0. */
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const char* data() const { return data_; }
  std::size_t size() const { return size_; }
  const std::string& path() const { return path_; }

  /** Copies [offset, offset + length) with pread, bypassing the mapping: touching a few rows through the mapping
   *  would map whole large folios of the page cache (MiB each on ext4 with large folios), counted in our RSS.
   *  \throws IOError. */
  void readAt(std::size_t offset, std::size_t length, void* out) const;

  /** Drops the resident pages of [offset, offset + length) from this process (they are re-read from the page cache
   *  on the next access), so a pass over the whole file does not leave it all counted in our RSS. */
  void release(std::size_t offset, std::size_t length) const;

 private:
  std::string path_;
  int fd_ = -1;
  const char* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace io
}  // namespace pcl_hfl
