// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file losses.h Training losses on descriptor batches (spec §5.3, §5.4). */
#include <ATen/ATen.h>

namespace pcl_hfl {
namespace training {

struct SmoothApOptions {
  double tau = 0.01;          ///< tau1
  int positives_per_query = 4;
};

/** TruncatedSmoothAP with Euclidean similarity S = -cdist(E, E): for each query its k most similar positives p,
 *  R_P = 1 + sum over the other positives of sigma((S_qz - S_qp) / tau), R_Omega = R_P + the same over negatives,
 *  AP_q = mean over valid p of R_P / R_Omega; loss = 1 - mean over queries with a positive.
 *  \param embeddings (B, D). \param positives, negatives (B, B) bool. \return a scalar (0-d) tensor; 0 with no
 *  valid query (no gradient then). */
at::Tensor truncatedSmoothAp(const at::Tensor& embeddings, const at::Tensor& positives, const at::Tensor& negatives,
                             const SmoothApOptions& options = SmoothApOptions());

/** MESA self-distillation: 50 * KLDiv_batchmean(log_softmax(E / 3), softmax(E_teacher / 3)). */
at::Tensor mesaDistillation(const at::Tensor& embeddings, const at::Tensor& teacher);

}  // namespace training
}  // namespace pcl_hfl
