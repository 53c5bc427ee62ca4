// SPDX-License-Identifier: BSD-3-Clause
// TruncatedSmoothAP (spec §5.3), the MESA distillation term (§5.4) and Adam (§5.6) against hand computations,
// finite differences and LibTorch's own Adam.
#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <torch/optim/adam.h>
#include <torch/utils.h>

#include <pcl_hfl/exceptions.h>

#include "training/checkpoint.h"
#include "training/adam.h"
#include "training/losses.h"

using namespace pcl_hfl::training;

namespace {

at::Tensor boolMask(const std::vector<std::vector<int>>& m) {
  const auto b = static_cast<std::int64_t>(m.size());
  auto t = at::zeros({b, b}, at::kBool);
  for (std::int64_t i = 0; i < b; ++i)
    for (std::int64_t j = 0; j < b; ++j) t[i][j] = static_cast<bool>(m[i][j]);
  return t;
}

double sigma(double x, double tau) { return 1.0 / (1.0 + std::exp(std::clamp(-x / tau, -50.0, 50.0))); }

/** Plain loops over the formula of spec §5.3, in double precision. */
double referenceLoss(const at::Tensor& e, const at::Tensor& pos, const at::Tensor& neg, double tau, int k) {
  const auto E = e.to(at::kDouble);
  const std::int64_t b = E.size(0);
  auto S = [&](std::int64_t i, std::int64_t j) { return -(E[i] - E[j]).norm().item<double>(); };
  double sum_ap = 0.0;
  int queries = 0;
  for (std::int64_t q = 0; q < b; ++q) {
    std::vector<std::pair<double, std::int64_t>> ps;
    for (std::int64_t z = 0; z < b; ++z)
      if (pos[q][z].item<bool>()) ps.push_back({S(q, z), z});
    std::sort(ps.begin(), ps.end(), [](const auto& a, const auto& c) { return a.first > c.first; });
    if (ps.size() > static_cast<std::size_t>(k)) ps.resize(static_cast<std::size_t>(k));
    if (ps.empty()) continue;
    double ap = 0.0;
    for (const auto& p : ps) {
      double rp = 1.0, rn = 0.0;
      for (std::int64_t z = 0; z < b; ++z) {
        const double s = sigma(S(q, z) - p.first, tau);
        if (pos[q][z].item<bool>() && z != p.second) rp += s;
        if (neg[q][z].item<bool>()) rn += s;
      }
      ap += rp / (rp + rn);
    }
    sum_ap += ap / ps.size();
    ++queries;
  }
  return queries ? 1.0 - sum_ap / queries : 0.0;
}

}  // namespace

TEST(TrainingLoss, HandComputedThreeElementCase) {
  // Points on a line at 0, 1, 3. Query 0: positive 1, negative 2 (2 is also query 1's negative and vice versa);
  // element 2 has no positive, so only queries 0 and 1 count.
  const auto e = at::tensor({0.0, 1.0, 3.0}, at::kDouble).view({3, 1});
  const auto pos = boolMask({{0, 1, 0}, {1, 0, 0}, {0, 0, 0}});
  const auto neg = boolMask({{0, 0, 1}, {0, 0, 1}, {1, 1, 0}});
  SmoothApOptions o;
  o.tau = 1.0;  // unsaturated sigmoids
  const double got = truncatedSmoothAp(e, pos, neg, o).item<double>();
  // q=0: p=1 (S=-1), z=2 (S=-3): sigma(-2). q=1: p=0 (S=-1), z=2 (S=-2): sigma(-1).
  const double s2 = 1.0 / (1.0 + std::exp(2.0)), s1 = 1.0 / (1.0 + std::exp(1.0));
  const double expected = 1.0 - 0.5 * (1.0 / (1.0 + s2) + 1.0 / (1.0 + s1));
  EXPECT_NEAR(got, expected, 1e-12);
  // The default tau = 0.01 saturates: both positives rank first, AP = 1, loss 0.
  EXPECT_NEAR(truncatedSmoothAp(e, pos, neg).item<double>(), 0.0, 1e-12);
  // Swapping roles (the negative nearer than the positive) saturates the other way: AP = 1/2 for both queries.
  const auto far = at::tensor({0.0, 3.0, 1.0}, at::kDouble).view({3, 1});
  EXPECT_NEAR(truncatedSmoothAp(far, pos, neg).item<double>(), 0.5, 1e-9);
}

TEST(TrainingLoss, MatchesLoopReferenceWithTruncationAndIgnoredElements) {
  at::manual_seed(3);
  const std::int64_t b = 12;
  auto e = at::randn({b, 8}, at::kDouble);
  e = e / e.norm(2, {1}, true);
  // Random relations: some queries with > 4 positives (truncation), some with none, some elements ignored.
  auto r = at::rand({b, b}, at::kDouble);
  r = (r + r.t()) / 2;
  auto pos = (r < 0.45).logical_and(at::eye(b, at::kBool).logical_not());
  auto neg = r > 0.6;
  pos[5].fill_(false);
  SmoothApOptions o;
  o.tau = 0.05;
  const double ref = referenceLoss(e, pos, neg, o.tau, o.positives_per_query);
  EXPECT_NEAR(truncatedSmoothAp(e, pos, neg, o).item<double>(), ref, 1e-10);
  o.positives_per_query = 2;
  EXPECT_NEAR(truncatedSmoothAp(e, pos, neg, o).item<double>(), referenceLoss(e, pos, neg, 0.05, 2), 1e-10);
  // No query has a positive: the loss is 0.
  EXPECT_EQ(truncatedSmoothAp(e, at::zeros({b, b}, at::kBool), neg, o).item<double>(), 0.0);
}

TEST(TrainingLoss, AutogradGradientMatchesFiniteDifferences) {
  at::manual_seed(5);
  const std::int64_t b = 8, d = 4;
  const auto e0 = at::randn({b, d}, at::kDouble);
  const auto pos = boolMask({{0, 1, 1, 0, 0, 0, 0, 0},
                             {1, 0, 1, 0, 0, 0, 0, 0},
                             {1, 1, 0, 0, 0, 0, 0, 0},
                             {0, 0, 0, 0, 1, 0, 0, 0},
                             {0, 0, 0, 1, 0, 0, 0, 0},
                             {0, 0, 0, 0, 0, 0, 1, 1},
                             {0, 0, 0, 0, 0, 1, 0, 1},
                             {0, 0, 0, 0, 0, 1, 1, 0}});
  auto neg = pos.logical_not().logical_and(at::eye(b, at::kBool).logical_not());
  neg[0][3] = false;  // ignored pairs (neither positive nor negative)
  neg[3][0] = false;
  SmoothApOptions o;
  o.tau = 0.5;  // smooth enough for central differences
  auto e = e0.clone().requires_grad_(true);
  truncatedSmoothAp(e, pos, neg, o).backward();
  const auto grad = e.grad();
  EXPECT_GT(grad.abs().max().item<double>(), 1e-4);
  const double h = 1e-6;
  for (std::int64_t i = 0; i < b; ++i)
    for (std::int64_t k = 0; k < d; ++k) {
      auto ep = e0.clone(), em = e0.clone();
      ep[i][k] += h;
      em[i][k] -= h;
      const double fd = (truncatedSmoothAp(ep, pos, neg, o).item<double>() -
                         truncatedSmoothAp(em, pos, neg, o).item<double>()) / (2 * h);
      EXPECT_NEAR(grad[i][k].item<double>(), fd, 1e-7) << i << "," << k;
    }
}

TEST(TrainingLoss, MesaDistillationIsScaledKlDivergence) {
  at::manual_seed(9);
  const auto e = at::randn({5, 16}, at::kDouble), t = at::randn({5, 16}, at::kDouble);
  const auto p = at::softmax(t / 3.0, 1), logq = at::log_softmax(e / 3.0, 1);
  double kl = 0.0;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 16; ++j)
      kl += p[i][j].item<double>() * (std::log(p[i][j].item<double>()) - logq[i][j].item<double>());
  EXPECT_NEAR(mesaDistillation(e, t).item<double>(), 50.0 * kl / 5.0, 1e-10);
  EXPECT_NEAR(mesaDistillation(t, t).item<double>(), 0.0, 1e-12);
}

TEST(TrainingAdam, MatchesTorchAdamWithWeightDecay) {
  at::manual_seed(1);
  auto a = at::randn({4, 3}).requires_grad_(true), b = at::randn({7}).requires_grad_(true);
  auto a2 = a.detach().clone().requires_grad_(true), b2 = b.detach().clone().requires_grad_(true);
  AdamOptions o;
  o.lr = 0.01;
  o.weight_decay = 1e-2;
  Adam ours({a, b}, o);
  torch::optim::Adam ref({a2, b2}, torch::optim::AdamOptions(0.01).weight_decay(1e-2));
  for (int step = 0; step < 5; ++step) {
    ours.zeroGrad();
    ref.zero_grad();
    ((a * a).sum() + (b.sin()).sum() * (step + 1)).backward();
    ((a2 * a2).sum() + (b2.sin()).sum() * (step + 1)).backward();
    ours.step();
    ref.step();
  }
  EXPECT_LT((a - a2).abs().max().item<double>(), 1e-6);
  EXPECT_LT((b - b2).abs().max().item<double>(), 1e-6);
}

TEST(TrainingAdam, StateDictRoundTripContinuesIdentically) {
  at::manual_seed(2);
  auto p = at::randn({6}).requires_grad_(true);
  AdamOptions o;
  o.lr = 0.05;
  Adam first({p}, o);
  for (int s = 0; s < 3; ++s) {
    first.zeroGrad();
    (p * p * p).sum().backward();
    first.step();
  }
  const auto state = first.stateDict(0.05);
  const auto& sd = state.toDict();
  ASSERT_TRUE(sd.find("state") && sd.find("param_groups"));
  const auto* s0 = sd.find("state")->toDict().find(static_cast<std::int64_t>(0));
  ASSERT_NE(s0, nullptr);
  EXPECT_EQ(pcl_hfl::model::toTensor(*s0->toDict().find("step")).item<double>(), 3.0);
  auto q = p.detach().clone().requires_grad_(true);
  Adam second({q}, o);
  second.loadStateDict(state, "test");
  for (auto* pair : {&first, &second}) {
    auto& t = pair == &first ? p : q;
    pair->zeroGrad();
    (t * t * t).sum().backward();
    pair->step();
  }
  EXPECT_EQ((p - q).abs().max().item<double>(), 0.0);
  auto wrong = at::randn({5}).requires_grad_(true);
  Adam third({wrong, q}, o);
  EXPECT_THROW(third.loadStateDict(state, "test"), pcl_hfl::FormatError);
}
