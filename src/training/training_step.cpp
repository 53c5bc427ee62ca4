// SPDX-License-Identifier: BSD-3-Clause
#include "training/training_step.h"

#include <chrono>

#include <torch/utils.h>

namespace pcl_hfl {
namespace training {
namespace {

void move(at::Tensor& t, const at::Device& d) {
  if (t.defined() && t.device() != d) t = t.to(d);
}

void move(model::TensorWindowLayout& wl, const at::Device& d) {
  move(wl.rpe_xyz, d);
  move(wl.leaky, d);
  move(wl.leaky_mask, d);
}

}  // namespace

void moveToDevice(model::TensorContext& ctx, const at::Device& d) {
  if (d.is_cpu()) return;
  move(ctx.input_feature, d);
  for (auto& kv : ctx.tables) {
    move(kv.second.neighbours, d);
    move(kv.second.neighbours_t, d);
    move(kv.second.children, d);
  }
  for (auto& kv : ctx.octf_windows) move(kv.second, d);
  for (auto& l : ctx.levels) {
    move(l.windows, d);
    move(l.pool_weights, d);
    move(l.adape_stats, d);
  }
  move(ctx.rtsa.gather, d);
  move(ctx.rtsa.scatter, d);
  move(ctx.rtsa.mask, d);
  for (auto& p : ctx.pool) {
    move(p.gather, d);
    move(p.mask, d);
  }
}

model::TensorContext buildChunkContext(const std::vector<PointMatrix>& clouds, const ModelConfig& config,
                                       const at::Device& device) {
  Octree octree(config.octree_depth);
  octree.build(clouds);
  auto ctx = model::buildTensorContext(octree, config);
  moveToDevice(ctx, device);
  return ctx;
}

std::vector<model::TensorContext> buildChunkContexts(const std::vector<std::vector<PointMatrix>>& chunks,
                                                     const ModelConfig& config, const at::Device& device) {
  std::vector<model::TensorContext> contexts;
  contexts.reserve(chunks.size());
  for (const auto& c : chunks) contexts.push_back(buildChunkContext(c, config, device));
  return contexts;
}

at::Tensor embedContexts(model::HotFormerLocNetImpl& net, const std::vector<model::TensorContext>& contexts) {
  torch::NoGradGuard no_grad;
  std::vector<at::Tensor> parts;
  for (const auto& ctx : contexts) parts.push_back(net.forward(ctx));
  return at::cat(parts, 0);
}

at::Tensor embedChunks(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                       const at::Device& device) {
  // One context at a time: only one sub-batch's octree is alive.
  torch::NoGradGuard no_grad;
  std::vector<at::Tensor> parts;
  for (const auto& c : chunks) parts.push_back(net.forward(buildChunkContext(c, net.config, device)));
  return at::cat(parts, 0);
}

StepResult multistagedBackward(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                               const BatchLoss& loss, const at::Device& device) {
  return multistagedBackward(net, buildChunkContexts(chunks, net.config, device), loss);
}

StepResult multistagedBackward(model::HotFormerLocNetImpl& net, const std::vector<model::TensorContext>& contexts,
                               const BatchLoss& loss) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  StepResult r;
  // Stage 1: descriptors without the autograd graph, from the contexts stage 3 uses again.
  const auto t0 = Clock::now();
  const auto e = embedContexts(net, contexts).requires_grad_(true);
  // Stage 2: dL/dE.
  const auto t1 = Clock::now();
  const auto l = loss(e);
  l.backward();
  const auto grad = e.grad();
  r.loss = l.item<double>();
  r.embeddings = e.detach();
  // Stage 3: per sub-batch, re-run with gradients and push dL/dE_chunk through it.
  const auto t2 = Clock::now();
  std::int64_t row = 0;
  for (const auto& ctx : contexts) {
    const auto ec = net.forward(ctx);
    ec.backward(grad.narrow(0, row, ec.size(0)));
    row += ec.size(0);
  }
  const auto t3 = Clock::now();
  r.forward_seconds = seconds(t0, t1);
  r.loss_seconds = seconds(t1, t2);
  r.backward_seconds = seconds(t2, t3);
  return r;
}

StepResult singlePassBackward(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                              const BatchLoss& loss, const at::Device& device) {
  std::vector<at::Tensor> parts;
  for (const auto& c : chunks) parts.push_back(net.forward(buildChunkContext(c, net.config, device)));
  const auto e = at::cat(parts, 0);
  const auto l = loss(e);
  l.backward();
  return {l.item<double>(), e.detach()};
}

}  // namespace training
}  // namespace pcl_hfl
