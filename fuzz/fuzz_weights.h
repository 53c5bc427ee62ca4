// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The network whose weights the weights fuzz target loads, and whose random weights its seeds hold: the smallest
// structure the config accepts (one block per stage, 8/16 channels), so that a seed stays under the fuzzer's 64 KiB.
#include <pcl_hfl/model/model_config.h>

#include "model/network_structure.h"

namespace pcl_hfl_fuzz {

inline const pcl_hfl::model::NetworkStructure& fuzzNetwork() {
  static const pcl_hfl::model::NetworkStructure structure = pcl_hfl::model::describeNetwork(pcl_hfl::ModelConfig::fromString(
      "[MODEL]\nmodel=HOTFormerLoc\nchannels=8,16\nnum_blocks=1,1\nnum_heads=1,2\nnum_pyramid_levels=3\n"
      "ct_size=1\nct_propagation=False\nADaPE_mode=cov\npatch_size=16\ninput_features=P\n"
      "downsample_input_embeddings=True\nnum_input_downsamples=2\ndisable_RPE=False\ngrad_checkpoint=True\n"
      "conv_norm=layernorm\nfeature_size=16\noutput_dim=32\npooling=PyramidAttnPoolMixer\n"
      "k_pooled_tokens=8,4,4\ncoordinates=cartesian\nnormalize_embeddings=True\n",
      "fuzz.cfg"));
  return structure;
}

}  // namespace pcl_hfl_fuzz
