// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file training_report.h What a training run records per epoch, and its two outputs for people: the CSV log and
 *  the curves (loss and validation AR@1 over the epochs). */
#include <cstddef>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace training {

struct ValidationResult {
  double ar1 = 0, ar5 = 0, ar1_percent = 0, mrr = 0;
  /** AR@1 (%) of a ranking drawn at random from the same candidates (the mean share of true positives among a
   *  query's candidates): the floor to read ar1 against, high where the validation clouds lie close together. */
  double chance_ar1 = 0;
  std::size_t num_queries = 0, num_evaluated = 0;
};

/** Wall seconds of an epoch's training phases (training_step.h): `data` reads and augments the clouds, `contexts`
 *  builds the sub-batches' octrees and their tensors; both run on the preparing thread when loading overlaps the
 *  steps, and `waiting_for_data` is what the training thread waited for them (all of their time when serial).
 *  `forward` = the passes without gradients (and the MESA teacher's), `backward` = the passes with gradients and
 *  their backward, `optimiser` = Adam (and the EMA update), `validation` = the epoch's validation. */
struct PhaseSeconds {
  double data = 0, contexts = 0, waiting_for_data = 0, forward = 0, loss = 0, backward = 0, optimiser = 0,
         validation = 0;
};

struct EpochRecord {
  int epoch = 0;
  double lr = 0;
  double loss = 0;                  ///< mean training loss over the epoch's batches
  int batches = 0, clouds = 0;
  double train_seconds = 0, clouds_per_second = 0;
  double train_cpu_seconds = 0;     ///< CPU seconds of the whole process over train_seconds (all its threads)
  PhaseSeconds phases;              ///< not kept in checkpoints or the log
  bool validated = false;
  ValidationResult validation;
  double peak_rss_mib = 0;
};

/** training_log.csv rows from records (header + one line per epoch). */
std::string epochLogCsv(const std::vector<EpochRecord>& records);

/** PNG with the training loss and the validation AR@1 over the epochs. Atomic. */
void writeTrainingCurves(const std::string& path, const std::vector<EpochRecord>& records);

}  // namespace training
}  // namespace pcl_hfl
