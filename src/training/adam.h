// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file adam.h Adam with coupled L2 weight decay, exactly torch.optim.Adam's update (amsgrad off), whose state can
 *  be written and read in the official `optimizer.state_dict()` layout so checkpoints round-trip with Python. */
#include <cstdint>
#include <string>
#include <vector>

#include <ATen/ATen.h>

#include "io/pickle.h"

namespace pcl_hfl {
namespace training {

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  double weight_decay = 0.0;
};

class Adam {
 public:
  Adam(std::vector<at::Tensor> params, const AdamOptions& options);

  void setLr(double lr) { options_.lr = lr; }
  double getLr() const { return options_.lr; }
  /** One update from the parameters' .grad() (parameters without a gradient are skipped, as in torch). */
  void step();
  void zeroGrad();

  /** {'state': {i: {'step', 'exp_avg', 'exp_avg_sq'}}, 'param_groups': [{'lr', 'betas', 'eps', 'weight_decay',
   *  'amsgrad', ..., 'initial_lr', 'params': [0..n-1]}]} as torch 1.13 writes it; tensors on the CPU. */
  io::PickleValue stateDict(double initial_lr) const;
  /** \throws FormatError (naming \p what) if the layout or a tensor shape does not match these parameters. */
  void loadStateDict(const io::PickleValue& state, const std::string& what);

 private:
  std::vector<at::Tensor> params_, exp_avg_, exp_avg_sq_;
  std::vector<std::int64_t> steps_;
  AdamOptions options_;
};

}  // namespace training
}  // namespace pcl_hfl
