// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: io::loadPointsPCD and io::streamPointsPCD on any bytes (every layout: ascii, binary,
// binary_compressed). Both keep their contracts, and where both read a file they agree on it.
#include <cmath>

#include <pcl_hfl/io/pcd_reader.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".pcd");
  bool loaded = false;
  pcl_hfl::io::LoadedCloud cloud;
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    cloud = pcl_hfl::io::loadPointsPCD(path);
    if (!cloud.points.allFinite() || cloud.num_in_file != static_cast<std::size_t>(cloud.points.rows()) + cloud.num_non_finite)
      std::abort();  // the reader's contract: finite points, every point of the file counted once
    loaded = true;
  });
  // The streaming reader, in chunks of 3 points (chunk boundaries) or of 2^20 (as the tiled map reads), chosen by
  // the input so that one pass covers both.
  {
    const std::size_t chunk_points = size % 2 == 0 ? 3 : std::size_t(1) << 20;
    pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
      std::size_t streamed = 0;
      const std::size_t n = pcl_hfl::io::streamPointsPCD(path, chunk_points, [&](const std::vector<Eigen::Vector3d>& chunk) {
        if (chunk.empty() || chunk.size() > chunk_points) std::abort();
        for (const auto& p : chunk)
          if (!p.allFinite()) std::abort();
        streamed += chunk.size();
      });
      if (streamed > n) std::abort();
      // Both read the file: the same number of points in it (the loader also drops points beyond float's range).
      if (loaded && (n != cloud.num_in_file || streamed < static_cast<std::size_t>(cloud.points.rows()))) {
        std::fprintf(stderr, "loadPointsPCD: %zu points, %zu finite; streamPointsPCD: %zu points, %zu finite\n",
                     cloud.num_in_file, static_cast<std::size_t>(cloud.points.rows()), n, streamed);
        std::abort();
      }
    });
  }
  return 0;
}
