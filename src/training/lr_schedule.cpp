#include <pcl_hfl/training/lr_schedule.h>

#include <algorithm>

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

}  // namespace training
}  // namespace pcl_hfl
