// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file lr_schedule.h The official learning-rate schedule (spec §5.6): SequentialLR of a LambdaLR warm-up
 *  (factor max(e / warmup, 1e-3)) and MultiStepLR(milestones, gamma), stepped once per epoch. SequentialLR restarts
 *  the second scheduler at the switch, so milestones count epochs after the warm-up. */
#include <vector>

namespace pcl_hfl {
namespace training {

struct LrSchedule {
  double base_lr = 8e-4;
  int warmup_epochs = 5;
  std::vector<int> milestones{50};
  double gamma = 0.1;

  /** The learning rate used during \p epoch (1-based). */
  double at(int epoch) const;
};

}  // namespace training
}  // namespace pcl_hfl
