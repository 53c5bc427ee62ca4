// SPDX-License-Identifier: BSD-3-Clause
#include "training/losses.h"

#include <algorithm>
#include <limits>

namespace pcl_hfl {
namespace training {

at::Tensor truncatedSmoothAp(const at::Tensor& e, const at::Tensor& positives, const at::Tensor& negatives,
                             const SmoothApOptions& o) {
  const std::int64_t b = e.size(0);
  const auto pos = positives.to(at::kBool), neg = negatives.to(at::kBool);
  const auto s = -at::cdist(e, e, 2.0);  // s[q][z]
  // The k most similar positives of each query (indices only: no gradient through the selection).
  const auto s_pos = s.detach().masked_fill(pos.logical_not(), -std::numeric_limits<double>::infinity());
  const std::int64_t k = std::min<std::int64_t>(o.positives_per_query, b);
  const auto top = std::get<1>(at::topk(s_pos, k, 1, true, true));  // (B, k)
  // sigma(q, p, z) with the official clamp of the exponent to [-50, 50].
  const auto diff = s.unsqueeze(1) - s.gather(1, top).unsqueeze(2);  // (B, k, B)
  const auto sig = 1.0 / (1.0 + at::exp(at::clamp(-diff / o.tau, -50.0, 50.0)));
  const auto posf = pos.to(e.scalar_type()).unsqueeze(1), negf = neg.to(e.scalar_type()).unsqueeze(1);
  const auto not_self = at::ones_like(sig).scatter_(2, top.unsqueeze(2), 0.0);
  const auto r_p = (sig * posf * not_self).sum(2) + 1.0;
  const auto r_omega = r_p + (sig * negf).sum(2);
  const auto valid = pos.gather(1, top).to(e.scalar_type());  // a selected index may not be a positive
  const auto n_valid = valid.sum(1);
  const auto rows = (n_valid > 0).to(e.scalar_type());
  const double n_rows = rows.sum().item<double>();
  if (n_rows == 0.0) return at::zeros({}, e.options());
  const auto ap = ((r_p / r_omega) * valid).sum(1) / n_valid.clamp_min(1.0);
  return 1.0 - (ap * rows).sum() / n_rows;
}

at::Tensor mesaDistillation(const at::Tensor& e, const at::Tensor& teacher) {
  const double t = 3.0;
  const auto log_p = at::log_softmax(e / t, 1);
  const auto q = at::softmax(teacher / t, 1);
  // KLDivLoss(batchmean)(input = log p, target = q) = sum q (log q - log p) / B.
  return 50.0 * (q * (at::log(q) - log_p)).sum() / e.size(0);
}

}  // namespace training
}  // namespace pcl_hfl
