// libFuzzer target: io::loadPointsPCD on any bytes (every layout: ascii, binary, binary_compressed).
#include <pcl_hfl/io/pcd_reader.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".pcd");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const auto cloud = pcl_hfl::io::loadPointsPCD(path);
    if (!cloud.points.allFinite() || cloud.num_in_file != static_cast<std::size_t>(cloud.points.rows()) + cloud.num_non_finite)
      std::abort();  // the reader's contract: finite points, every point of the file counted once
  });
  return 0;
}
