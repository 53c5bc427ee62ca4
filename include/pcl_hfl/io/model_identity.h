// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file model_identity.h What made a descriptor: descriptors are comparable only when their identities agree, so
 *  descriptor files, indexes and saved maps record it and refuse to mix. */
#include <string>

namespace pcl_hfl {
namespace io {

/** Which model (and input pipeline) produced a descriptor. Descriptors are comparable only when all fields agree. */
struct ModelIdentity {
  std::string preset;         ///< preset name (e.g. "cswp"), empty for a custom configuration
  std::string config_hash;    ///< digest of the model configuration
  std::string weights_hash;   ///< digest of the weights file
  std::string preprocessing;  ///< the preprocessing used, e.g. "normalise=bbox;coords=cartesian;depth=7"
  std::string precision = "fp32";  ///< arithmetic of the network ("fp32", "bf16"); files without it are fp32

  /** The same network, weights, preprocessing and arithmetic. The digests decide: the preset is a label, so
   *  `--preset default` and `--model-config models/default.cfg` describe alike. Identities without a config digest
   *  (hand-made files) compare their presets too. */
  bool operator==(const ModelIdentity& o) const {
    const bool by_digest = !config_hash.empty() && !o.config_hash.empty();
    return (by_digest || preset == o.preset) && config_hash == o.config_hash && weights_hash == o.weights_hash &&
           preprocessing == o.preprocessing && precision == o.precision;
  }
  bool operator!=(const ModelIdentity& o) const { return !(*this == o); }
  /** One line for error messages: "preset=cswp config=ab12.. weights=cd34.. preprocessing=.. precision=fp32". */
  std::string toString() const;
};

}  // namespace io
}  // namespace pcl_hfl
