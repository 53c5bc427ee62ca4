// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file network_weights.h The weights of one network structure as float32 arrays in one block, matched strictly
 *  to the structure's parameter list (spec §4). */
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "model/network_structure.h"
#include "model/state_dict.h"

namespace pcl_hfl {
namespace model {

class NetworkWeights {
 public:
  /** Strict load: every parameter of \p structure must be present with its shape and a floating-point dtype, and no
   *  other key may exist. Contiguous float32 arrays (what torch.save writes) are used in place, keeping their
   *  storage alive; others are converted to float32 copies. \throws ModelError naming the first offending key. */
  static NetworkWeights fromStateDict(const NetworkStructure& structure, ArrayStateDict state);
  /** Deterministic random weights drawn from \p seed with the official schemes of each parameter (spec §5.7), from
   *  a generator of our own (std::mt19937_64 and Box-Muller): the same on every machine. */
  static NetworkWeights random(const NetworkStructure& structure, std::uint64_t seed);

  /** The float32 values of \p name (row-major, its shape). \throws ModelError for an unknown name. */
  const float* get(const std::string& name) const;

  /** The weights as a state dict in the structure's order (for writing). */
  ArrayStateDict toStateDict() const;
  const std::vector<ParameterSpec>& parameters() const { return params_; }

 private:
  std::vector<ParameterSpec> params_;
  std::unordered_map<std::string, const float*> values_;  ///< every parameter's float32 values
  std::vector<std::shared_ptr<const void>> owners_;        ///< what keeps them alive
};

}  // namespace model
}  // namespace pcl_hfl
