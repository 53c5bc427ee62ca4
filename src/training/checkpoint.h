#pragma once
/** \file checkpoint.h Official HOTFormerLoc weights (.pth state dicts, .ckpt training checkpoints) as LibTorch
 *  tensors: the archive and pickle are read and written by the core (io/torch_archive.h; LibTorch 1.13's
 *  torch::pickle_load rejects the OrderedDict torch.save writes), this turns their arrays into tensors and back. */
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <ATen/ATen.h>

#include "io/pickle.h"

namespace pcl_hfl {
namespace model {

struct NamedTensor {
  std::string name;
  at::Tensor tensor;
};
/** A state dict in file order (the order of the model's named_parameters()/named_buffers() walk). */
using StateDict = std::vector<NamedTensor>;

/** Which weights of a file to read. */
enum class CheckpointEntry {
  Auto,     ///< the top-level dict if it maps names to tensors (a .pth), else its 'model_state_dict'
  Model,    ///< 'model_state_dict' of a training checkpoint
  ModelEma  ///< 'model_ema_state_dict' of a training checkpoint, with timm's 'module.' key prefix removed
};

/** A pickled array as a tensor over the same memory (the tensor keeps the array's storage alive).
 *  \throws FormatError unless \p v is an array. */
at::Tensor toTensor(const io::PickleValue& v);
/** A tensor as a pickled array over the same memory (moved to the CPU first if needed). Tensors that share a
 *  storage give arrays that share one, so they are written once. \throws InvalidInputError for tensors that cannot
 *  be written (undefined, sparse, quantized, of an unsupported dtype). */
io::PickleValue toPickle(const at::Tensor& t);

/** \throws IOError if the file cannot be read, FormatError if it is not a torch archive, is corrupt, or lacks the
 *  requested entry, or the entry is not a mapping of names to tensors. */
StateDict loadStateDict(const std::string& path, CheckpointEntry entry = CheckpointEntry::Auto);

/** The element-wise mean of the weights of several files (checkpoint averaging along one training run: it evens out
 *  the epoch-to-epoch noise of single checkpoints, models/README.md). Every file must hold the same keys and shapes;
 *  the result has the first file's order and dtypes. One path gives loadStateDict's dict.
 *  \throws InvalidInputError for no path, ModelError for files that disagree, as loadStateDict for unreadable ones. */
StateDict loadAveragedStateDict(const std::vector<std::string>& paths, CheckpointEntry entry = CheckpointEntry::Auto);

/** Writes the official .pth layout: torch.save (zip) of an OrderedDict with a `_metadata` attribute mapping each
 *  module prefix ('' included) to {'version': 1}, so Python's torch.load + load_state_dict accept it. Atomic.
 *  \throws InvalidInputError for duplicate names or unsupported tensors, IOError on write failure. */
void saveStateDict(const std::string& path, const StateDict& sd);

/** The OrderedDict (with `_metadata`) that saveStateDict writes: for embedding in training checkpoints. */
io::PickleValue stateDictToPickle(const StateDict& sd);
/** The inverse; `what` names the value in errors (e.g. "'x.ckpt' model_state_dict").
 *  \throws FormatError unless `v` is a dict of string keys to tensors. */
StateDict stateDictFromPickle(const io::PickleValue& v, const std::string& what);

/** Writes a training checkpoint dict {'epoch', 'model_state_dict', <extra entries in order>}, the layout of the
 *  official trainer, which adds 'optim_state_dict', 'sched_state_dict', 'model_ema_state_dict' (keys prefixed
 *  'module.'), 'wandb_id' and 'best_avg_AR_1' (the parity fixtures use 'optimizer_state_dict'). Atomic.
 *  \throws InvalidInputError if an extra entry repeats a key, IOError on write failure. */
void saveTrainingCheckpoint(const std::string& path, int64_t epoch, const StateDict& model,
                            const std::vector<std::pair<std::string, io::PickleValue>>& extra = {});

}  // namespace model
}  // namespace pcl_hfl
