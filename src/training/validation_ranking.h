// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file validation_ranking.h The trainer's held-out measure from descriptors: every validation cloud queries all
 *  the others (optionally only those of other runs), a true positive lies within a radius. */
#include <cstddef>
#include <vector>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/training/trainer.h>

namespace pcl_hfl {
namespace training {

struct ValidationRankingOptions {
  double eval_distance = 25.0;  ///< metres, 2-D
  bool skip_same_run = false;
};

/** Recall figures of \p queries against \p database (both n x dim row-major, row i = entries[i]), ranked by
 *  evaluation::rankExact as pcl_hfl_eval ranks; a query's own row is never a candidate. */
ValidationResult rankValidation(const std::vector<float>& queries, const std::vector<float>& database, int dim,
                                const std::vector<datasets::ManifestEntry>& entries, const ValidationRankingOptions& options);

}  // namespace training
}  // namespace pcl_hfl
