// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: ModelConfig::fromString (the official [MODEL] key=value format); what it accepts is valid.
#include <pcl_hfl/model/model_config.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  pcl_hfl::ModelConfig config;
  bool read = false;
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    config = pcl_hfl::ModelConfig::fromString(std::string(reinterpret_cast<const char*>(data), size), "fuzz.cfg");
    config.validate();
    read = true;
  });
  // Not a reader's message: a config without inference settings is told which options to give (one line, longer).
  if (read) pcl_hfl_fuzz::expectOnlyTypedErrors([&] { config.preprocessing(); }, 400);
  return 0;
}
