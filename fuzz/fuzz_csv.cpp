// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer targets: the positions CSV (retrieval::readPositionsCsv, -DPCL_HFL_FUZZ_POSITIONS), the dataset
// manifest (datasets::DatasetManifest::fromCsv, -DPCL_HFL_FUZZ_MANIFEST) and the map's pose files (format detection,
// then datasets::readMapPoses in every format: positions, manifest, KITTI, TUM; -DPCL_HFL_FUZZ_POSE_FILES): one
// source, the same rules.
#include <cmath>
#include <cstdlib>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/map_poses.h>
#include <pcl_hfl/retrieval/positions.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".csv");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
#if defined(PCL_HFL_FUZZ_POSITIONS)
    for (const auto& r : pcl_hfl::retrieval::readPositionsCsv(path))
      if (!std::isfinite(r.position.x) || !std::isfinite(r.position.y) || !std::isfinite(r.position.z)) std::abort();
#elif defined(PCL_HFL_FUZZ_POSE_FILES)
    try {
      pcl_hfl::datasets::detectPoseFileFormat(path);
    } catch (const pcl_hfl::Exception&) {
    }
    using F = pcl_hfl::datasets::PoseFileFormat;
    for (F format : {F::kPositions, F::kManifest, F::kKitti, F::kTum}) try {
        const std::vector<std::string> names{"000000.pcd", "scans/000001.pcd", "1597042001.250000.pcd", "a.pcd"};
        for (const auto& r : pcl_hfl::datasets::readMapPoses(path, format, names)) {
          const auto& p = r.position;
          if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) std::abort();
          // Every pose it returns is a rigid transform.
          if (p.has_orientation && std::abs(p.qx * p.qx + p.qy * p.qy + p.qz * p.qz + p.qw * p.qw - 1.0) > 1e-9)
            std::abort();
        }
      } catch (const pcl_hfl::Exception&) {
      }
#elif defined(PCL_HFL_FUZZ_MANIFEST)
    for (const auto& e : pcl_hfl::datasets::DatasetManifest::fromCsv(path).entries)
      if (!std::isfinite(e.x) || !std::isfinite(e.y) || !std::isfinite(e.z) || e.file.empty()) std::abort();
#endif
  });
  return 0;
}
