// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The network whose weights the weights fuzz target loads, and whose random weights its seeds hold: small, so that
// seeds and mutations stay quick (the tiny fixtures' structure).
#include <pcl_hfl/model/model_config.h>

#include "model/network_structure.h"

namespace pcl_hfl_fuzz {

inline const pcl_hfl::model::NetworkStructure& fuzzNetwork() {
  static const pcl_hfl::model::NetworkStructure structure = pcl_hfl::model::describeNetwork(pcl_hfl::ModelConfig::fromString(
      "[MODEL]\nmodel=HOTFormerLoc\nchannels=16,32\nnum_blocks=2,2\nnum_heads=2,4\nnum_pyramid_levels=3\n"
      "ct_size=1\nct_propagation=False\nADaPE_mode=cov\npatch_size=16\ninput_features=P\n"
      "downsample_input_embeddings=True\nnum_input_downsamples=2\ndisable_RPE=False\ngrad_checkpoint=True\n"
      "conv_norm=layernorm\nfeature_size=32\noutput_dim=256\npooling=PyramidAttnPoolMixer\n"
      "k_pooled_tokens=74,36,18\ncoordinates=cartesian\nnormalize_embeddings=True\n",
      "fuzz.cfg"));
  return structure;
}

}  // namespace pcl_hfl_fuzz
