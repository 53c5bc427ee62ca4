#include "io/torch_archive.h"

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/reader_guard.h"
#include "io/zip_archive.h"

namespace pcl_hfl {
namespace io {

namespace {

/** Keeps the mapping alive for a storage used in place, and drops its pages from this process when the last array
 *  over it dies (they are re-read from the page cache if touched again). */
struct MappedPages {
  std::shared_ptr<const MappedFile> mapping;
  std::size_t offset = 0, size = 0;
  ~MappedPages() { mapping->release(offset, size); }
};

}  // namespace

PickleValue loadTorchArchive(const std::string& path) {
  const ZipArchiveReader zip(path);
  if (zip.has("byteorder") && zip.read("byteorder") != "little")
    throw FormatError("'" + path + "' holds big-endian tensors, which are unsupported");
  if (!zip.has("data.pkl")) throw FormatError("'" + path + "' is not a torch archive (no data.pkl record)");
  const std::string pickled = zip.read("data.pkl");
  return unpickle(pickled.data(), pickled.size(), path,
                  [&](const std::string& key, ScalarType dtype, int64_t numel) -> std::shared_ptr<ArrayStorage> {
    const std::string name = "data/" + key;
    const std::size_t element = elementSize(dtype);
    const std::uint64_t size = zip.size(name);  // FormatError naming the record when absent
    // Compare before touching the data, so a corrupt size cannot request absurd memory.
    if (static_cast<std::uint64_t>(numel) > size / element || size != static_cast<std::uint64_t>(numel) * element)
      throw FormatError("'" + path + "': storage '" + clipped(key) + "' has " + std::to_string(size) + " bytes, expected " +
                        std::to_string(numel) + " elements");
    if (zip.isStored(name)) {
      const ZipArchiveReader::Span span = zip.stored(name);  // CRC-checked
      if (span.offset % element == 0) {
        auto pages = std::make_shared<MappedPages>(MappedPages{zip.mapping(), span.offset, span.size});
        pages->mapping->release(span.offset, span.size);  // paged back in from the page cache when used
        return std::make_shared<ArrayStorage>(ArrayStorage{span.data, span.size, dtype, pages});
      }
    }
    // Compressed (re-zipped) or unaligned records: into the heap.
    const std::string bytes = zip.read(name);
    const NdArray flat = NdArray::fromBytes(dtype, {numel}, bytes.data(), bytes.size());
    return flat.storage;
  });
}

void saveTorchArchive(const std::string& path, const PickleValue& value) {
  std::vector<std::shared_ptr<ArrayStorage>> storages;
  const std::string pickled = pickle(value, &storages);
  AtomicFileWriter file(path);
  ZipArchiveWriter zip(file.stream(), "archive/");
  zip.add("data.pkl", pickled.data(), pickled.size());
  zip.add("byteorder", "little", 6);  // torch >= 2.1 reads it; older versions ignore it
  for (std::size_t k = 0; k < storages.size(); ++k)
    zip.add("data/" + std::to_string(k), storages[k]->data, storages[k]->nbytes);
  zip.add("version", "3\n", 2);  // the archive format version torch.save writes
  zip.finish();
  file.commit();
}

}  // namespace io
}  // namespace pcl_hfl
