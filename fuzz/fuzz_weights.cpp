// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: a weights file (.pth / .ckpt) read as the inference library loads a model: the state dict of the
// archive (model/state_dict.h), matched strictly to a network's parameters and copied as float32 from any dtype and
// strides (model/network_weights.h). Every weight the load accepts is touched.
#include "fuzz_support.h"
#include "fuzz_weights.h"
#include "model/network_weights.h"
#include "model/state_dict.h"

namespace {
volatile float g_sink;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".pth");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const auto& structure = pcl_hfl_fuzz::fuzzNetwork();
    const auto weights =
        pcl_hfl::model::NetworkWeights::fromStateDict(structure, pcl_hfl::model::readStateDict(path));
    for (const auto& p : weights.parameters()) g_sink = weights.get(p.name)[p.numel() - 1];
  });
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] { (void)pcl_hfl::model::readAveragedStateDict({path, path}); });
  return 0;
}
