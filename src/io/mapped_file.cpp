// SPDX-License-Identifier: BSD-3-Clause
#include "io/mapped_file.h"

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

MappedFile::MappedFile(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  auto fail = [&](const std::string& why) {
    ::close(fd_);
    throw IOError("cannot map '" + path + "': " + why);
  };
  struct stat st;
  if (::fstat(fd_, &st) != 0) fail(std::strerror(errno));
  if (!S_ISREG(st.st_mode)) fail("not a regular file");
  size_ = static_cast<std::size_t>(st.st_size);
  if (size_ > 0) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd_, 0);
    if (p == MAP_FAILED) fail(std::strerror(errno));
    data_ = static_cast<const char*>(p);
  }
  // The descriptor and the mapping keep the file alive even when it is renamed over.
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(const_cast<char*>(data_), size_);
  ::close(fd_);
}

void MappedFile::readAt(std::size_t offset, std::size_t length, void* out) const {
  if (offset > size_ || length > size_ - offset) throw IOError("'" + path_ + "': read past the end of the file");
  char* dst = static_cast<char*>(out);
  while (length > 0) {
    const ssize_t got = ::pread(fd_, dst, length, static_cast<off_t>(offset));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) throw IOError("cannot read '" + path_ + "': " + (got < 0 ? std::strerror(errno) : "file shrank"));
    dst += got;
    offset += static_cast<std::size_t>(got);
    length -= static_cast<std::size_t>(got);
  }
}

void MappedFile::release(std::size_t offset, std::size_t length) const {
  if (!data_ || offset >= size_) return;
  const std::size_t page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
  const std::size_t begin = (offset + page - 1) / page * page;  // only whole pages inside the range
  const std::size_t end = std::min(offset + length, size_) / page * page;
  if (end > begin) ::madvise(const_cast<char*>(data_) + begin, end - begin, MADV_DONTNEED);
}

}  // namespace io
}  // namespace pcl_hfl
