// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The schedule's position in the layout of the official trainer's `sched_state_dict`: torch.optim.lr_scheduler
// SequentialLR([LambdaLR warm-up, MultiStepLR], milestones=[warmup_epochs]).state_dict(), so the Python trainer can
// resume from our checkpoints (SequentialLR.load_state_dict needs '_schedulers', LambdaLR's needs 'lr_lambdas').
#include <pcl_hfl/training/lr_schedule.h>

#include "io/pickle.h"

namespace pcl_hfl {
namespace training {

/** After `epochs_done` scheduler steps (one per finished epoch). */
io::PickleValue schedulerStateDict(const LrSchedule& schedule, int epochs_done);

}  // namespace training
}  // namespace pcl_hfl
