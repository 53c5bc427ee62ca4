// SPDX-License-Identifier: BSD-3-Clause
#include "training/gradient_checkpoint.h"

#include <mutex>
#include <string>

#include <ATen/Context.h>
#include <ATen/core/Generator.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/csrc/autograd/function.h>
#include <torch/csrc/autograd/functions/utils.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace model {

namespace {

using torch::autograd::variable_list;

// The generator random draws on `device` use by default (stochastic depth masks come from it).
at::Generator defaultGenerator(const at::Device& device) {
  return device.is_cpu() ? at::detail::getDefaultCPUGenerator() : at::globalContext().defaultGenerator(device);
}

at::Tensor generatorState(const at::Device& device) {
  auto gen = defaultGenerator(device);
  std::lock_guard<std::mutex> lock(gen.mutex());
  return gen.get_state();
}

void setGeneratorState(const at::Device& device, const at::Tensor& state) {
  auto gen = defaultGenerator(device);
  std::lock_guard<std::mutex> lock(gen.mutex());
  gen.set_state(state);
}

struct CheckpointBackward : torch::autograd::Node {
  TensorFunction fn;
  std::vector<at::Tensor> inputs;  // detached
  std::vector<bool> input_needs_grad;
  at::Device device = at::kCPU;
  at::Tensor rng_state;  // at the start of the forward, so the recomputation draws the same masks

  std::string name() const override { return "pcl_hfl::CheckpointBackward"; }

  variable_list apply(variable_list&& grads) override {
    if (!fn) throw ModelError("a checkpointed block was backpropagated twice");
    std::vector<at::Tensor> leaves;
    for (std::size_t i = 0; i < inputs.size(); ++i) leaves.push_back(inputs[i].detach().requires_grad_(input_needs_grad[i]));
    std::vector<at::Tensor> outputs;
    {
      at::AutoGradMode grad_mode(true);
      const at::Tensor current = generatorState(device);
      setGeneratorState(device, rng_state);
      outputs = fn(leaves);
      setGeneratorState(device, current);
    }
    std::vector<at::Tensor> roots, root_grads;
    for (std::size_t i = 0; i < outputs.size() && i < grads.size(); ++i)
      if (grads[i].defined() && outputs[i].requires_grad()) {
        roots.push_back(outputs[i]);
        root_grads.push_back(grads[i]);
      }
    if (!roots.empty()) torch::autograd::backward(roots, root_grads);
    variable_list input_grads;
    for (auto& leaf : leaves) input_grads.push_back(leaf.requires_grad() ? leaf.grad() : at::Tensor());
    release_variables();
    return input_grads;
  }

  void release_variables() override {
    inputs.clear();
    fn = nullptr;
  }
};

}  // namespace

std::vector<at::Tensor> checkpointed(const TensorFunction& fn, const std::vector<at::Tensor>& inputs) {
  if (!at::GradMode::is_enabled() || inputs.empty()) return fn(inputs);
  auto node = std::shared_ptr<CheckpointBackward>(new CheckpointBackward(), torch::autograd::deleteNode);
  node->device = inputs.front().device();
  node->rng_state = generatorState(node->device);
  std::vector<at::Tensor> outputs;
  {
    at::NoGradGuard no_grad;
    outputs = fn(inputs);
  }
  node->fn = fn;
  for (const auto& t : inputs) {
    node->inputs.push_back(t.detach());
    node->input_needs_grad.push_back(t.requires_grad());
  }
  node->set_next_edges(torch::autograd::collect_next_edges(inputs));
  torch::autograd::set_history(outputs, node);
  return outputs;
}

}  // namespace model
}  // namespace pcl_hfl
