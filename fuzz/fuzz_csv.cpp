// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer targets: the positions CSV (retrieval::readPositionsCsv, -DPCL_HFL_FUZZ_POSITIONS) and the dataset
// manifest (datasets::DatasetManifest::fromCsv, -DPCL_HFL_FUZZ_MANIFEST): one source, two readers, the same rules.
#include <cmath>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/retrieval/positions.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".csv");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
#if defined(PCL_HFL_FUZZ_POSITIONS)
    for (const auto& r : pcl_hfl::retrieval::readPositionsCsv(path))
      if (!std::isfinite(r.position.x) || !std::isfinite(r.position.y) || !std::isfinite(r.position.z)) std::abort();
#elif defined(PCL_HFL_FUZZ_MANIFEST)
    for (const auto& e : pcl_hfl::datasets::DatasetManifest::fromCsv(path).entries)
      if (!std::isfinite(e.x) || !std::isfinite(e.y) || !std::isfinite(e.z) || e.file.empty()) std::abort();
#endif
  });
  return 0;
}
