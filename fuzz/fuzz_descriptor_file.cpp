// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: io::decodeDescriptorFile (binary .desc and the pcl_hfl PCD form); what it accepts must write
// back and read again to the same set.
#include <cstring>

#include <pcl_hfl/io/descriptor_file.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const std::string bytes(reinterpret_cast<const char*>(data), size);
    const pcl_hfl::io::DescriptorSet set = pcl_hfl::io::decodeDescriptorFile(bytes, "fuzz.desc");
    for (const auto format : {pcl_hfl::io::DescriptorFileFormat::kBinary, pcl_hfl::io::DescriptorFileFormat::kPcd}) {
      const auto again = pcl_hfl::io::decodeDescriptorFile(pcl_hfl::io::encodeDescriptorFile(set, format), "again");
      if (again.names != set.names || again.model != set.model || again.descriptor_size != set.descriptor_size ||
          again.data.size() != set.data.size() ||
          (!set.data.empty() && std::memcmp(again.data.data(), set.data.data(), set.data.size() * sizeof(float)) != 0))
        std::abort();
    }
  });
  return 0;
}
