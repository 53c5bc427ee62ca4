// SPDX-License-Identifier: BSD-3-Clause
#include "io/torch_archive.h"

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/reader_guard.h"
#include "io/zip_archive.h"

namespace pcl_hfl {
namespace io {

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
      // pread straight into the storage's heap buffer, then the CRC over it: one copy and no page of the file mapped
      // into this process (mapped, a 141 MB weights file cost two rounds of page faults and a copy out of the mapping).
      const std::size_t bytes = static_cast<std::size_t>(size);
      std::shared_ptr<char[]> buffer(new char[bytes ? bytes : 1]);
      zip.readStoredInto(name, buffer.get());
      return std::make_shared<ArrayStorage>(ArrayStorage{buffer.get(), bytes, dtype, std::shared_ptr<void>(buffer, buffer.get())});
    }
    // Compressed (re-zipped) records: inflated into the heap.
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
