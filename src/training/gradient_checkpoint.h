// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Gradient checkpointing (the official configs' grad_checkpoint=True, spec §5.2): a block runs forward without
// keeping its activations, and backward recomputes it from its saved inputs, with the same random draws (stochastic
// depth), then backpropagates through the recomputation. Training memory then holds block inputs, not activations.
#include <functional>
#include <vector>

#include <ATen/ATen.h>

namespace pcl_hfl {
namespace model {

using TensorFunction = std::function<std::vector<at::Tensor>(const std::vector<at::Tensor>&)>;

/** `fn(inputs)`, with activations recomputed in backward instead of stored. Without grad mode it is plain
 *  `fn(inputs)`. `fn` is kept until backward: it must capture what it needs by value. Parameters used inside `fn`
 *  receive their gradients during the recomputation's backward (as PyTorch's reentrant checkpoint). */
std::vector<at::Tensor> checkpointed(const TensorFunction& fn, const std::vector<at::Tensor>& inputs);

}  // namespace model
}  // namespace pcl_hfl
