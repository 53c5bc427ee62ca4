// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file training_step.h Forward passes over sub-batches and the multistaged backpropagation of spec §5.2. */
#include <chrono>
#include <functional>
#include <optional>
#include <vector>

#include <ATen/ATen.h>

#include <pcl_hfl/octree/octree.h>

#include "model/inference_network.h"
#include "training/network.h"

namespace pcl_hfl {
namespace training {

using StepClock = std::chrono::steady_clock;
/** Wall seconds since \p t0 (the trainer's phase timers). */
inline double secondsSince(StepClock::time_point t0) {
  return std::chrono::duration<double>(StepClock::now() - t0).count();
}

/** Every tensor of an octree context moved to \p device (a no-op on the CPU). */
void moveToDevice(model::TensorContext& ctx, const at::Device& device);

/** One sub-batch's octree as LibTorch's tensors and, when kept, as the inference library's plain context, from
 *  which stage 1 runs on the inference network (embedContexts). */
struct SubBatchContext {
  model::TensorContext tensors;
  std::optional<model::OctreeContext> plain;
};
/** One sub-batch's contexts from one octree of \p clouds; \p keep_plain keeps the plain context too (CPU only). */
SubBatchContext buildSubBatchContext(const std::vector<PointMatrix>& clouds, const ModelConfig& config,
                                     const at::Device& device, bool keep_plain);
/** The network's input for one sub-batch: its merged octree as tensors on \p device. Clouds must already be
 *  prepared (in the octree frame, cylindrical if the config says so). */
model::TensorContext buildChunkContext(const std::vector<PointMatrix>& clouds, const ModelConfig& config,
                                       const at::Device& device);
/** buildSubBatchContext of every sub-batch, in batch order. */
std::vector<SubBatchContext> buildChunkContexts(const std::vector<std::vector<PointMatrix>>& chunks,
                                                const ModelConfig& config, const at::Device& device,
                                                bool keep_plain);

/** The inference library's network over \p net's current parameters (their own memory: no copy; valid while they
 *  are not reallocated). */
model::InferenceNetwork inferenceNetworkOf(const model::HotFormerLocNetImpl& net);

/** Loss of the whole batch from its (B, D) descriptors. */
using BatchLoss = std::function<at::Tensor(const at::Tensor& embeddings)>;

struct StepResult {
  double loss = 0.0;
  at::Tensor embeddings;  ///< (B, D), detached
  /** Wall seconds of the stages: forward passes without gradients (stage 1), the loss and dL/dE (stage 2), the
   *  forward passes with gradients and their backward (stage 3; all of it for singlePassBackward). */
  double forward_seconds = 0.0, loss_seconds = 0.0, backward_seconds = 0.0;
};

/** Multistaged backpropagation: (1) descriptors of every sub-batch without gradients, (2) the loss on their
 *  concatenation and its gradient dL/dE, (3) per sub-batch a forward pass with gradients and E.backward(dL/dE).
 *  Gradients accumulate into the parameters' .grad(); activations are bounded by one sub-batch (every sub-batch's
 *  context is built first and kept for the step).
 *  \param chunks prepared clouds of each sub-batch, in batch order.
 *  \param inference_stage1 stage 1 on the inference network where embedContexts can (false: on LibTorch). */
StepResult multistagedBackward(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                               const BatchLoss& loss, const at::Device& device, bool inference_stage1 = true);
/** The same from the sub-batches' contexts (buildChunkContexts), which stages 1 and 3 share: each octree is built
 *  once per step. Stage 1 runs as embedContexts does. */
StepResult multistagedBackward(model::HotFormerLocNetImpl& net, const std::vector<SubBatchContext>& contexts,
                               const BatchLoss& loss);

/** The same gradient by one ordinary backward pass through all sub-batches (holds every activation). */
StepResult singlePassBackward(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                              const BatchLoss& loss, const at::Device& device);

/** Descriptors of prepared sub-batches without gradients, in the network's current train/eval mode. */
at::Tensor embedChunks(model::HotFormerLocNetImpl& net, const std::vector<std::vector<PointMatrix>>& chunks,
                       const at::Device& device);
/** The same from the sub-batches' contexts: by the inference network over the same weights when every plain
 *  context is kept, the network is on the CPU and its forward is deterministic (not net.isStochastic()); the same
 *  descriptors within float rounding (1e-5, tested), somewhat faster (docs/training.md). Else by LibTorch. */
at::Tensor embedContexts(model::HotFormerLocNetImpl& net, const std::vector<SubBatchContext>& contexts);

}  // namespace training
}  // namespace pcl_hfl
