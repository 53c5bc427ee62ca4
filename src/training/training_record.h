// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The trainer's record of a run: per-epoch figures in the checkpoint (so a resumed run keeps its whole log), the
// CSV log and the curves.
#include <vector>

#include <pcl_hfl/training/training_report.h>

#include "io/pickle.h"

namespace pcl_hfl {
namespace training {

io::PickleValue recordToPickle(const EpochRecord& record);
/** \throws FormatError naming a missing field. */
EpochRecord recordFromPickle(const io::PickleValue& value);

}  // namespace training
}  // namespace pcl_hfl
