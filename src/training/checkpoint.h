// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file checkpoint.h Official HOTFormerLoc weights (.pth state dicts, .ckpt training checkpoints) as LibTorch
 *  tensors, for training: the files are read, averaged and written as arrays (model/state_dict.h, over the core's
 *  archive and pickle code; LibTorch 1.13's torch::pickle_load rejects the OrderedDict torch.save writes), this
 *  turns the arrays into tensors over the same memory and back. */
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <ATen/ATen.h>

#include "io/pickle.h"
#include "model/state_dict.h"

namespace pcl_hfl {
namespace model {

struct NamedTensor {
  std::string name;
  at::Tensor tensor;
};
/** A state dict in file order (the order of the model's named_parameters()/named_buffers() walk). */
using StateDict = std::vector<NamedTensor>;

/** A pickled array as a tensor over the same memory (the tensor keeps the array's storage alive).
 *  \throws FormatError unless \p v is an array. */
at::Tensor toTensor(const io::PickleValue& v);
/** A tensor as a pickled array over the same memory (moved to the CPU first if needed). Tensors that share a
 *  storage give arrays that share one, so they are written once. \throws InvalidInputError for tensors that cannot
 *  be written (undefined, sparse, quantized, of an unsupported dtype). */
io::PickleValue toPickle(const at::Tensor& t);

/** readStateDict's arrays as tensors. \throws as readStateDict. */
StateDict loadStateDict(const std::string& path, CheckpointEntry entry = CheckpointEntry::Auto);

/** readAveragedStateDict's arrays as tensors. \throws as readAveragedStateDict. */
StateDict loadAveragedStateDict(const std::vector<std::string>& paths, CheckpointEntry entry = CheckpointEntry::Auto);

/** Writes the official .pth layout: torch.save (zip) of an OrderedDict with a `_metadata` attribute mapping each
 *  module prefix ('' included) to {'version': 1}, so Python's torch.load + load_state_dict accept it. Atomic.
 *  \throws InvalidInputError for duplicate names or unsupported tensors, IOError on write failure. */
void saveStateDict(const std::string& path, const StateDict& sd);

/** The OrderedDict (with `_metadata`) that saveStateDict writes: for embedding in training checkpoints. */
io::PickleValue stateDictToPickle(const StateDict& sd);
/** The tensors as arrays over the same memory. \throws InvalidInputError for tensors that cannot be written. */
ArrayStateDict toArrays(const StateDict& sd);
/** The arrays as tensors over the same memory. */
StateDict toTensors(const ArrayStateDict& arrays);

/** Writes a training checkpoint dict {'epoch', 'model_state_dict', <extra entries in order>}, the layout of the
 *  official trainer, which adds 'optim_state_dict', 'sched_state_dict', 'model_ema_state_dict' (keys prefixed
 *  'module.'), 'wandb_id' and 'best_avg_AR_1' (the parity fixtures use 'optimizer_state_dict'). Atomic.
 *  \throws InvalidInputError if an extra entry repeats a key, IOError on write failure. */
void saveTrainingCheckpoint(const std::string& path, int64_t epoch, const StateDict& model,
                            const std::vector<std::pair<std::string, io::PickleValue>>& extra = {});

}  // namespace model
}  // namespace pcl_hfl
