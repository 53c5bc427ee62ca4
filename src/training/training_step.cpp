// SPDX-License-Identifier: BSD-3-Clause
#include "training/training_step.h"

#include <algorithm>
#include <chrono>

#include <torch/utils.h>

#include "model/network_weights.h"
#include "training/checkpoint.h"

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

SubBatchContext buildSubBatchContext(const std::vector<PointMatrix>& clouds, const ModelConfig& config,
                                     const at::Device& device, bool keep_plain) {
  Octree octree(config.octree_depth);
  octree.build(clouds);
  auto plain = model::buildOctreeContext(octree, config);
  SubBatchContext sb;
  sb.tensors = model::toTensorContext(plain);
  moveToDevice(sb.tensors, device);
  if (keep_plain && device.is_cpu()) sb.plain = std::move(plain);
  return sb;
}

model::TensorContext buildChunkContext(const std::vector<PointMatrix>& clouds, const ModelConfig& config,
                                       const at::Device& device) {
  return buildSubBatchContext(clouds, config, device, false).tensors;
}

std::vector<SubBatchContext> buildChunkContexts(const std::vector<std::vector<PointMatrix>>& chunks,
                                                const ModelConfig& config, const at::Device& device,
                                                bool keep_plain) {
  std::vector<SubBatchContext> contexts;
  contexts.reserve(chunks.size());
  for (const auto& c : chunks) contexts.push_back(buildSubBatchContext(c, config, device, keep_plain));
  return contexts;
}

model::InferenceNetwork inferenceNetworkOf(const model::HotFormerLocNetImpl& net) {
  return model::InferenceNetwork(
      net.structure, model::NetworkWeights::fromStateDict(net.structure, model::toArrays(model::stateDictOf(net))));
}

at::Tensor embedContexts(model::HotFormerLocNetImpl& net, const std::vector<SubBatchContext>& contexts) {
  torch::NoGradGuard no_grad;
  // Plain contexts are only kept on the CPU (buildSubBatchContext).
  const bool plain = !contexts.empty() && !net.isStochastic() &&
                     std::all_of(contexts.begin(), contexts.end(),
                                 [](const SubBatchContext& c) { return c.plain.has_value(); });
  if (plain) {
    // No InferenceThreadScope: the kernels run on the training's thread beside OpenBLAS, as validation does.
    auto inference = inferenceNetworkOf(net);
    inference.setLowPrecision(net.productPrecision() == Precision::kBFloat16);  // stage 3's products
    std::vector<float> d;
    for (const auto& c : contexts) {
      const auto part = inference.descriptors(*c.plain);
      d.insert(d.end(), part.begin(), part.end());
    }
    const std::int64_t D = net.config.output_dim;
    return at::from_blob(d.data(), {static_cast<std::int64_t>(d.size()) / D, D}, at::kFloat).clone();
  }
  std::vector<at::Tensor> parts;
  for (const auto& ctx : contexts) parts.push_back(net.forward(ctx.tensors));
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
                               const BatchLoss& loss, const at::Device& device, bool inference_stage1) {
  return multistagedBackward(net, buildChunkContexts(chunks, net.config, device, inference_stage1), loss);
}

StepResult multistagedBackward(model::HotFormerLocNetImpl& net, const std::vector<SubBatchContext>& contexts,
                               const BatchLoss& loss) {
  StepResult r;
  // Stage 1: descriptors without the autograd graph, from the contexts stage 3 uses again.
  auto t = StepClock::now();
  const auto e = embedContexts(net, contexts).requires_grad_(true);
  r.forward_seconds = secondsSince(t);
  // Stage 2: dL/dE.
  t = StepClock::now();
  const auto l = loss(e);
  l.backward();
  const auto grad = e.grad();
  r.loss = l.item<double>();
  r.embeddings = e.detach();
  r.loss_seconds = secondsSince(t);
  // Stage 3: per sub-batch, re-run with gradients and push dL/dE_chunk through it.
  t = StepClock::now();
  std::int64_t row = 0;
  for (const auto& ctx : contexts) {
    const auto ec = net.forward(ctx.tensors);
    ec.backward(grad.narrow(0, row, ec.size(0)));
    row += ec.size(0);
  }
  r.backward_seconds = secondsSince(t);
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
