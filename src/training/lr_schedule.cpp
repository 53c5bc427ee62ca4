// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/training/lr_schedule.h>

#include <algorithm>

#include "training/scheduler_state.h"

namespace pcl_hfl {
namespace training {

double LrSchedule::at(int epoch) const {
  const int e = std::max(epoch, 1) - 1;  // the schedulers' last_epoch
  if (e < warmup_epochs) return base_lr * std::max(static_cast<double>(e) / warmup_epochs, 1e-3);
  const int after = e - warmup_epochs;
  double lr = base_lr;
  for (int m : milestones)
    if (after >= m) lr *= gamma;
  return lr;
}

io::PickleValue schedulerStateDict(const LrSchedule& schedule, int epochs_done) {
  using io::PickleValue;
  const int e = std::max(epochs_done, 0), w = schedule.warmup_epochs;
  const double lr = schedule.at(e + 1);  // what the optimiser holds after e steps
  // SequentialLR steps the warm-up for last_epoch 1..w-1, then the milestones scheduler with step(0) at w and plain
  // steps after; both start at last_epoch -1 / 0 after SequentialLR's constructor.
  const bool switched = e >= w;
  auto lrScheduler = [&](int last_epoch, int step_count, double last_lr) {
    PickleValue d = PickleValue::dict();
    d.toDict().set("base_lrs", PickleValue::list({schedule.base_lr}));
    d.toDict().set("last_epoch", last_epoch);
    d.toDict().set("verbose", false);
    d.toDict().set("_step_count", step_count);
    d.toDict().set("_get_lr_called_within_step", false);
    d.toDict().set("_last_lr", PickleValue::list({last_lr}));
    return d;
  };
  PickleValue warmup = lrScheduler(switched ? w - 1 : e, 1 + std::min(e, w - 1), switched ? schedule.at(w) : lr);
  warmup.toDict().set("lr_lambdas", PickleValue::list({PickleValue()}));  // a function: not saved
  PickleValue steps = lrScheduler(switched ? e - w : -1, 1 + (switched ? e - w + 1 : 0), lr);
  PickleValue milestones = PickleValue::dict();  // a Counter in Python; get_lr only tests membership and reads
  for (int m : schedule.milestones) {
    const PickleValue* seen = milestones.toDict().find(static_cast<int64_t>(m));
    milestones.toDict().set(m, seen ? seen->toInt() + 1 : 1);
  }
  steps.toDict().set("milestones", milestones);
  steps.toDict().set("gamma", schedule.gamma);

  PickleValue top = PickleValue::dict();
  top.toDict().set("_milestones", PickleValue::list({w}));
  top.toDict().set("last_epoch", e);
  top.toDict().set("_last_lr", PickleValue::list({lr}));
  top.toDict().set("_schedulers", PickleValue::list({warmup, steps}));
  return top;
}

}  // namespace training
}  // namespace pcl_hfl
