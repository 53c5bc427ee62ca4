// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer targets: io::loadTorchArchive on a torch.save zip (-DPCL_HFL_FUZZ_TORCH_ARCHIVE) and io::unpickle on
// raw pickle bytes (-DPCL_HFL_FUZZ_UNPICKLE). Every array of a result is walked to its first and last element, so
// a view reaching outside its storage is a sanitizer report.
#include <vector>

#include "fuzz_support.h"
#include "io/pickle.h"
#include "io/torch_archive.h"

namespace {

using pcl_hfl::io::PickleValue;

volatile char g_sink;

void touch(const PickleValue& v) {
  switch (v.kind()) {
    case PickleValue::Kind::Array: {
      const auto& a = v.toArray();
      if (a.numel() == 0) return;
      std::int64_t first = a.offset, last = a.offset;
      for (std::size_t d = 0; d < a.shape.size(); ++d) (a.strides[d] < 0 ? first : last) += (a.shape[d] - 1) * a.strides[d];
      const std::size_t element = pcl_hfl::io::elementSize(a.dtype());
      g_sink = a.storage->data[static_cast<std::size_t>(first) * element];
      g_sink = a.storage->data[static_cast<std::size_t>(last) * element + element - 1];
      return;
    }
    case PickleValue::Kind::List:
    case PickleValue::Kind::Tuple:
      for (const auto& item : v.toList()) touch(item);
      return;
    case PickleValue::Kind::Dict:
      for (const auto& [key, value] : v.toDict().items()) {
        touch(key);
        touch(value);
      }
      for (const auto& [name, value] : v.toDict().attributes) touch(value);
      return;
    default:
      return;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
#if defined(PCL_HFL_FUZZ_TORCH_ARCHIVE)
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".pth");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] { touch(pcl_hfl::io::loadTorchArchive(path)); });
#elif defined(PCL_HFL_FUZZ_UNPICKLE)
  // Storages as a torch archive provides them, with a size bound standing in for the file's size.
  const auto storages = [size](const std::string&, pcl_hfl::io::ScalarType dtype, std::int64_t numel) {
    const std::size_t element = pcl_hfl::io::elementSize(dtype);
    if (numel < 0 || static_cast<std::uint64_t>(numel) > (std::uint64_t(1) << 16) / element + size)
      throw pcl_hfl::FormatError("fuzz.pkl: storage of " + std::to_string(numel) + " elements");
    const std::vector<char> zeros(static_cast<std::size_t>(numel) * element);
    return pcl_hfl::io::NdArray::fromBytes(dtype, {numel}, zeros.data(), zeros.size()).storage;
  };
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] { touch(pcl_hfl::io::unpickle(reinterpret_cast<const char*>(data), size, "fuzz.pkl", storages)); });
#endif
  return 0;
}
