// SPDX-License-Identifier: BSD-3-Clause
#include "io/zip_archive.h"

#include <algorithm>
#include <cstring>

#include <zlib.h>

#include <pcl_hfl/exceptions.h>

#include "io/descriptor_file_codec.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

namespace {

constexpr std::uint32_t kLocalHeader = 0x04034b50;
constexpr std::uint32_t kCentralHeader = 0x02014b50;
constexpr std::uint32_t kEndOfDirectory = 0x06054b50;
constexpr std::uint32_t kZip64EndOfDirectory = 0x06064b50;
constexpr std::uint32_t kZip64Locator = 0x07064b50;
constexpr std::size_t kAlignment = 64;  // torch.save's kFieldAlignment: tensors can be used in place
constexpr std::uint16_t kUtf8Flag = 0x0800;

std::uint64_t le(const char* p, std::size_t n) {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(static_cast<std::uint8_t>(p[i])) << (8 * i);
  return v;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Reading

void ZipArchiveReader::bad(const std::string& why) const { throw FormatError("'" + path_ + "' is corrupt: " + why); }

ZipArchiveReader::ZipArchiveReader(const std::string& path)
    : path_(path), mapping_(std::make_shared<const MappedFile>(path)) {
  const char* d = mapping_->data();
  const std::uint64_t size = mapping_->size();
  if (size < 22 || le(d, 4) != kLocalHeader)
    throw FormatError("'" + path + "' is not a zip archive (as torch.save writes .pth/.ckpt files)");
  // The end-of-directory record sits in the last 22 bytes plus at most a 64 KiB comment.
  const std::uint64_t lowest = size > 22 + 65535 ? size - 22 - 65535 : 0;
  std::uint64_t eocd = size - 22;
  while (le(d + eocd, 4) != kEndOfDirectory) {
    if (eocd == lowest) bad("no end of central directory");
    --eocd;
  }
  std::uint64_t entries = le(d + eocd + 10, 2);
  std::uint64_t cd_size = le(d + eocd + 12, 4);
  std::uint64_t cd_offset = le(d + eocd + 16, 4);
  if (entries == 0xffff || cd_size == 0xffffffff || cd_offset == 0xffffffff) {
    // zip64: the locator just before the end record points at the zip64 end record.
    if (eocd < 20 || le(d + eocd - 20, 4) != kZip64Locator) bad("no zip64 locator");
    const std::uint64_t z64 = le(d + eocd - 20 + 8, 8);
    if (size < 56 || z64 > size - 56 || le(d + z64, 4) != kZip64EndOfDirectory) bad("no zip64 end of central directory");
    entries = le(d + z64 + 32, 8);
    cd_size = le(d + z64 + 40, 8);
    cd_offset = le(d + z64 + 48, 8);
  }
  if (cd_offset > size || cd_size > size - cd_offset) bad("central directory outside the file");
  if (entries > cd_size / 46) bad("central directory claims " + std::to_string(entries) + " entries");
  const char* cd = d + cd_offset;
  std::uint64_t pos = 0;
  for (std::uint64_t i = 0; i < entries; ++i) {
    if (cd_size - pos < 46 || le(cd + pos, 4) != kCentralHeader) bad("corrupt central directory");
    Entry e;
    e.method = static_cast<std::uint16_t>(le(cd + pos + 10, 2));
    e.crc = static_cast<std::uint32_t>(le(cd + pos + 16, 4));
    e.compressed_size = le(cd + pos + 20, 4);
    e.size = le(cd + pos + 24, 4);
    e.local_header = le(cd + pos + 42, 4);
    const std::uint64_t name_len = le(cd + pos + 28, 2), extra_len = le(cd + pos + 30, 2),
                        comment_len = le(cd + pos + 32, 2);
    if (cd_size - pos - 46 < name_len + extra_len + comment_len) bad("corrupt central directory");
    // zip64 extra field (id 1): the 64-bit values of the fields that read 0xffffffff, in this order.
    for (std::uint64_t x = 0; x + 4 <= extra_len;) {
      const char* field = cd + pos + 46 + name_len + x;
      const std::uint64_t id = le(field, 2), len = le(field + 2, 2);
      if (x + 4 + len > extra_len) bad("corrupt extra field");
      if (id == 1) {
        std::uint64_t at = 4;
        for (std::uint64_t* v : {&e.size, &e.compressed_size, &e.local_header})
          if (*v == 0xffffffff) {
            if (at + 8 > 4 + len) bad("short zip64 extra field");
            *v = le(field + at, 8);
            at += 8;
          }
      }
      x += 4 + len;
    }
    const std::string name(cd + pos + 46, name_len);
    if (i == 0) prefix_ = name.substr(0, name.find('/') + 1);
    entries_[name] = e;
    pos += 46 + name_len + extra_len + comment_len;
  }
}

const ZipArchiveReader::Entry& ZipArchiveReader::entry(const std::string& name) const {
  const auto it = entries_.find(prefix_ + name);
  if (it == entries_.end()) throw FormatError("'" + path_ + "' has no record '" + clipped(name) + "'");
  return it->second;
}

bool ZipArchiveReader::has(const std::string& name) const { return entries_.count(prefix_ + name) > 0; }
std::uint64_t ZipArchiveReader::size(const std::string& name) const {
  const Entry& e = entry(name);
  checkedDataOffset(name, e);
  return e.size;
}
bool ZipArchiveReader::isStored(const std::string& name) const { return entry(name).method == 0; }

std::uint64_t ZipArchiveReader::checkedDataOffset(const std::string& name, const Entry& e) const {
  const std::uint64_t size = mapping_->size();
  const char* d = mapping_->data();
  if (e.local_header > size || size - e.local_header < 30 || le(d + e.local_header, 4) != kLocalHeader)
    bad("record '" + clipped(name) + "' has no local header");
  const std::uint64_t begin = e.local_header + 30 + le(d + e.local_header + 26, 2) + le(d + e.local_header + 28, 2);
  if (begin > size || size - begin < e.compressed_size) bad("record '" + clipped(name) + "' extends past the end of the file");
  if (e.method != 0 && e.method != 8) bad("record '" + clipped(name) + "' uses compression method " + std::to_string(e.method));
  if (e.method == 0 && e.compressed_size != e.size) bad("record '" + clipped(name) + "' has two sizes");
  // Deflate expands by at most 1032:1 (a 258-byte match per 2 bits), so a larger claim is refused before anything
  // is allocated for it.
  if (e.method != 0 && (e.size > (std::uint64_t(1) << 40) || e.size > e.compressed_size * 1032 + 1024))
    bad("record '" + clipped(name) + "' claims " + std::to_string(e.size) + " bytes from " +
        std::to_string(e.compressed_size) + " compressed");
  return begin;
}

void ZipArchiveReader::readStoredInto(const std::string& name, void* out) const {
  const Entry& e = entry(name);
  if (e.method != 0) bad("record '" + clipped(name) + "' is compressed");
  const std::uint64_t begin = checkedDataOffset(name, e);
  mapping_->readAt(static_cast<std::size_t>(begin), static_cast<std::size_t>(e.size), out);
  if (!codec::checksumMatches(codec::crc32(static_cast<const char*>(out), static_cast<std::size_t>(e.size)), e.crc))
    bad("record '" + clipped(name) + "' fails its CRC check");
}

std::string ZipArchiveReader::read(const std::string& name) const {
  const Entry& e = entry(name);
  const std::uint64_t begin = checkedDataOffset(name, e);  // before the size is trusted for an allocation
  if (e.method == 0) {
    std::string out(static_cast<std::size_t>(e.size), '\0');
    readStoredInto(name, out.data());
    return out;
  }
  // Inflate must produce exactly the declared (bounded) size.
  std::string out(static_cast<std::size_t>(e.size), '\0');
  z_stream z{};
  if (inflateInit2(&z, -MAX_WBITS) != Z_OK) bad("cannot start inflating '" + clipped(name) + "'");
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(mapping_->data() + begin));
  std::uint64_t in_left = e.compressed_size, out_done = 0;
  int rc = Z_OK;
  while (rc == Z_OK) {
    const uInt in_chunk = static_cast<uInt>(std::min<std::uint64_t>(in_left, 1u << 30));
    const uInt out_chunk = static_cast<uInt>(std::min<std::uint64_t>(e.size - out_done, 1u << 30));
    z.avail_in = in_chunk;
    z.next_out = reinterpret_cast<Bytef*>(&out[0] + out_done);
    z.avail_out = out_chunk;
    rc = inflate(&z, Z_NO_FLUSH);
    in_left -= in_chunk - z.avail_in;
    out_done += out_chunk - z.avail_out;
    if (rc == Z_OK && in_chunk == z.avail_in && out_chunk == z.avail_out) rc = Z_BUF_ERROR;  // no progress
  }
  inflateEnd(&z);
  if (rc != Z_STREAM_END || out_done != e.size) bad("record '" + clipped(name) + "' does not inflate to its size");
  if (!codec::checksumMatches(codec::crc32(out.data(), out.size()), e.crc)) bad("record '" + clipped(name) + "' fails its CRC check");
  return out;
}

// ---------------------------------------------------------------------------------------------------------------
// Writing

ZipArchiveWriter::ZipArchiveWriter(std::ostream& out, std::string prefix) : out_(out), prefix_(std::move(prefix)) {}

void ZipArchiveWriter::write(const void* data, std::size_t size) {
  out_.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out_) throw IOError("cannot write the archive");
  position_ += size;
  if (position_ >= 0xffffffffu) throw IOError("archive larger than 4 GiB (zip64 is not written)");
}

void ZipArchiveWriter::add(const std::string& name, const void* data, std::size_t size) {
  Entry e{prefix_ + name, codec::crc32(static_cast<const char*>(data), size), size, position_};
  // A padding extra field ("FB", as torch.save) puts the data on a 64-byte boundary.
  const std::size_t header = 30 + e.name.size();
  std::size_t pad = (kAlignment - (position_ + header + 4) % kAlignment) % kAlignment;
  std::string h;
  codec::Writer w(h);
  w.put<std::uint32_t>(kLocalHeader);
  w.put<std::uint16_t>(20);  // version needed: 2.0
  w.put<std::uint16_t>(kUtf8Flag);
  w.put<std::uint16_t>(0);  // stored
  w.put<std::uint32_t>(0);  // time, date
  w.put<std::uint32_t>(e.crc);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(size));
  w.put<std::uint32_t>(static_cast<std::uint32_t>(size));
  w.put<std::uint16_t>(static_cast<std::uint16_t>(e.name.size()));
  w.put<std::uint16_t>(static_cast<std::uint16_t>(4 + pad));
  w.bytes(e.name.data(), e.name.size());
  w.put<std::uint16_t>(0x4246);  // "FB"
  w.put<std::uint16_t>(static_cast<std::uint16_t>(pad));
  h.append(pad, 'Z');
  write(h.data(), h.size());
  write(data, size);
  entries_.push_back(std::move(e));
}

void ZipArchiveWriter::finish() {
  std::string cd;
  codec::Writer w(cd);
  for (const Entry& e : entries_) {
    w.put<std::uint32_t>(kCentralHeader);
    w.put<std::uint16_t>(20);  // version made by
    w.put<std::uint16_t>(20);  // version needed
    w.put<std::uint16_t>(kUtf8Flag);
    w.put<std::uint16_t>(0);
    w.put<std::uint32_t>(0);
    w.put<std::uint32_t>(e.crc);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(e.size));
    w.put<std::uint32_t>(static_cast<std::uint32_t>(e.size));
    w.put<std::uint16_t>(static_cast<std::uint16_t>(e.name.size()));
    w.put<std::uint16_t>(0);  // extra
    w.put<std::uint16_t>(0);  // comment
    w.put<std::uint16_t>(0);  // disk
    w.put<std::uint16_t>(0);  // internal attributes
    w.put<std::uint32_t>(0);  // external attributes
    w.put<std::uint32_t>(static_cast<std::uint32_t>(e.offset));
    w.bytes(e.name.data(), e.name.size());
  }
  if (entries_.size() >= 0xffff) throw IOError("archive with more than 65534 records (zip64 is not written)");
  const std::uint64_t cd_offset = position_, cd_size = cd.size();
  w.put<std::uint32_t>(kEndOfDirectory);
  w.put<std::uint16_t>(0);
  w.put<std::uint16_t>(0);
  w.put<std::uint16_t>(static_cast<std::uint16_t>(entries_.size()));
  w.put<std::uint16_t>(static_cast<std::uint16_t>(entries_.size()));
  w.put<std::uint32_t>(static_cast<std::uint32_t>(cd_size));
  w.put<std::uint32_t>(static_cast<std::uint32_t>(cd_offset));
  w.put<std::uint16_t>(0);  // comment
  write(cd.data(), cd.size());
}

}  // namespace io
}  // namespace pcl_hfl
