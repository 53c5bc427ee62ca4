// SPDX-License-Identifier: BSD-3-Clause
#include "training/adam.h"

#include <cmath>

#include <torch/utils.h>

#include <pcl_hfl/exceptions.h>

#include "training/checkpoint.h"

namespace pcl_hfl {
namespace training {

Adam::Adam(std::vector<at::Tensor> params, const AdamOptions& options)
    : params_(std::move(params)), steps_(params_.size(), 0), options_(options) {
  for (const auto& p : params_) {
    exp_avg_.push_back(at::zeros_like(p));
    exp_avg_sq_.push_back(at::zeros_like(p));
  }
}

void Adam::step() {
  torch::NoGradGuard no_grad;
  const auto& o = options_;
  for (std::size_t i = 0; i < params_.size(); ++i) {
    auto& p = params_[i];
    if (!p.grad().defined()) continue;
    auto g = p.grad();
    if (o.weight_decay != 0.0) g = g.add(p, o.weight_decay);
    const std::int64_t t = ++steps_[i];
    exp_avg_[i].mul_(o.beta1).add_(g, 1.0 - o.beta1);
    exp_avg_sq_[i].mul_(o.beta2).addcmul_(g, g, 1.0 - o.beta2);
    const double bc1 = 1.0 - std::pow(o.beta1, static_cast<double>(t));
    const double bc2 = 1.0 - std::pow(o.beta2, static_cast<double>(t));
    const auto denom = (exp_avg_sq_[i].sqrt() / std::sqrt(bc2)).add_(o.eps);
    p.addcdiv_(exp_avg_[i], denom, -o.lr / bc1);
  }
}

void Adam::zeroGrad() {
  for (auto& p : params_)
    if (p.grad().defined()) p.mutable_grad() = at::Tensor();
}

io::PickleValue Adam::stateDict(double initial_lr) const {
  using io::PickleValue;
  auto state = PickleValue::dict();
  for (std::size_t i = 0; i < params_.size(); ++i) {
    if (steps_[i] == 0) continue;  // torch has no state for a parameter never stepped
    auto s = PickleValue::dict();
    s.toDict().set("step", model::toPickle(at::scalar_tensor(static_cast<double>(steps_[i]), at::kFloat)));
    s.toDict().set("exp_avg", model::toPickle(exp_avg_[i].detach().cpu().contiguous()));
    s.toDict().set("exp_avg_sq", model::toPickle(exp_avg_sq_[i].detach().cpu().contiguous()));
    state.toDict().set(static_cast<std::int64_t>(i), s);
  }
  auto group = PickleValue::dict();
  auto& g = group.toDict();
  g.set("lr", options_.lr);
  g.set("betas", PickleValue::tuple({options_.beta1, options_.beta2}));
  g.set("eps", options_.eps);
  g.set("weight_decay", options_.weight_decay);
  g.set("amsgrad", false);
  g.set("maximize", false);
  g.set("foreach", PickleValue());
  g.set("capturable", false);
  g.set("differentiable", false);
  g.set("fused", PickleValue());
  g.set("initial_lr", initial_lr);
  std::vector<PickleValue> ids;
  for (std::size_t i = 0; i < params_.size(); ++i) ids.emplace_back(static_cast<std::int64_t>(i));
  g.set("params", PickleValue::list(ids));
  auto top = PickleValue::dict();
  top.toDict().set("state", state);
  top.toDict().set("param_groups", PickleValue::list({group}));
  return top;
}

void Adam::loadStateDict(const io::PickleValue& v, const std::string& what) {
  const auto* state = v.toDict().find("state");
  const auto* groups = v.toDict().find("param_groups");
  if (!state || !groups) throw FormatError(what + " lacks 'state' or 'param_groups'");
  const auto& group_list = groups->toList();
  if (group_list.size() != 1) throw FormatError(what + " has " + std::to_string(group_list.size()) +
                                                " parameter groups, expected 1");
  const auto* ids = group_list[0].toDict().find("params");
  if (!ids || ids->toList().size() != params_.size())
    throw FormatError(what + " covers " + std::to_string(ids ? ids->toList().size() : 0) + " parameters, the model has " +
                      std::to_string(params_.size()));
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < params_.size(); ++i) {
    const auto* s = state->toDict().find(ids->toList()[i].toInt());
    if (!s) {
      steps_[i] = 0;
      exp_avg_[i].zero_();
      exp_avg_sq_[i].zero_();
      continue;
    }
    const auto* step = s->toDict().find("step");
    const auto* m = s->toDict().find("exp_avg");
    const auto* q = s->toDict().find("exp_avg_sq");
    if (!step || !m || !q) throw FormatError(what + " parameter " + std::to_string(i) + " lacks Adam state");
    const at::Tensor mt = model::toTensor(*m), qt = model::toTensor(*q);
    if (mt.sizes() != params_[i].sizes() || qt.sizes() != params_[i].sizes())
      throw FormatError(what + " parameter " + std::to_string(i) + " has state of another shape");
    steps_[i] = step->isArray() ? std::llround(model::toTensor(*step).item<double>()) : step->toInt();
    exp_avg_[i].copy_(mt);
    exp_avg_sq_[i].copy_(qt);
  }
}

}  // namespace training
}  // namespace pcl_hfl
