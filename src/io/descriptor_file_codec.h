// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Private helpers shared by the .desc and index file formats: little-endian fields, bounds-checked reading, CRC-32.
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include <libdeflate.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {
namespace codec {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the file formats are little-endian; add byte swapping");

/** CRC-32 (zip's, zlib's and PNG's) of \p size bytes, continuing \p crc. libdeflate's carry-less-multiply version:
 *  ~3x zlib 1.2's table-driven one here, which was 0.04-0.15 s of loading a 141 MB weights file. */
inline std::uint32_t crc32(const char* data, std::size_t size, std::uint32_t crc = 0) {
  if (size == 0) return crc;
  return libdeflate_crc32(crc, data, size);
}

/** The one comparison of a stored checksum. Fuzzing builds (FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION, fuzz/) accept
 *  every checksum, so that mutated inputs reach the parsers behind the check instead of stopping at it. */
inline bool checksumMatches(std::uint32_t computed, std::uint32_t stored) {
#ifdef FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION
  (void)computed;
  (void)stored;
  return true;
#else
  return computed == stored;
#endif
}

/** Appends little-endian fields to a byte string. */
class Writer {
 public:
  explicit Writer(std::string& out) : out_(out) {}
  template <typename T>
  void put(T value) {
    out_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void bytes(const void* data, std::size_t size) { out_.append(static_cast<const char*>(data), size); }
  /** u32 length, then the bytes. */
  void string(std::string_view s) {
    put<std::uint32_t>(static_cast<std::uint32_t>(s.size()));
    out_.append(s);
  }
  void padTo(std::size_t alignment) {
    while (out_.size() % alignment) out_.push_back('\0');
  }
  std::size_t size() const { return out_.size(); }

 private:
  std::string& out_;
};

/** Reads fields from a byte buffer; every read past the end throws FormatError("<path>: truncated ..."). */
class Reader {
 public:
  Reader(const char* data, std::size_t size, std::string path) : data_(data), size_(size), path_(std::move(path)) {}
  template <typename T>
  T get(const char* what) {
    T value;
    std::memcpy(&value, take(sizeof(T), what), sizeof(T));
    return value;
  }
  const char* take(std::size_t n, const char* what) {
    if (n > size_ - pos_)
      throw FormatError(path_ + ": truncated file (" + what + " needs " + std::to_string(n) + " bytes at offset " +
                        std::to_string(pos_) + ", only " + std::to_string(size_ - pos_) + " left)");
    const char* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  std::string string(const char* what) { return std::string(stringView(what)); }
  /** The same field in place (valid while the buffer is). */
  std::string_view stringView(const char* what) {
    const auto n = get<std::uint32_t>(what);
    return std::string_view(take(n, what), n);
  }
  void skipTo(std::size_t alignment, const char* what) {
    if (pos_ % alignment) take(alignment - pos_ % alignment, what);
  }
  std::size_t position() const { return pos_; }
  std::size_t remaining() const { return size_ - pos_; }
  const std::string& path() const { return path_; }

 private:
  const char* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::string path_;
};

/** Throws FormatError unless the last 4 of the `size` bytes are the CRC-32 of everything before them. */
inline void verifyTrailingCrc(const char* bytes, std::size_t size, const std::string& path) {
  if (size < 4) throw FormatError(path + ": truncated file (no checksum)");
  std::uint32_t stored;
  std::memcpy(&stored, bytes + size - 4, 4);
  if (!checksumMatches(crc32(bytes, size - 4), stored))
    throw FormatError(path + ": checksum mismatch (file is corrupt)");
}

}  // namespace codec
}  // namespace io
}  // namespace pcl_hfl
