// libFuzzer target: ModelConfig::fromString (the official [MODEL] key=value format); what it accepts is valid.
#include <pcl_hfl/model/model_config.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const auto config = pcl_hfl::ModelConfig::fromString(std::string(reinterpret_cast<const char*>(data), size), "fuzz.cfg");
    config.validate();
    config.preprocessing();
  });
  return 0;
}
