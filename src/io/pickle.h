// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pickle.h A safe subset of Python pickle, reading and writing, with no LibTorch: the data.pkl of torch.save
 *  archives (tensors as strided views of storages) and the official dataset pickles (numpy arrays, TrainingTuple).
 *
 *  Only the opcodes those files use are understood, and only the globals of one profile are resolved: a torch
 *  checkpoint never resolves numpy or dataset classes, a dataset pickle never resolves torch ones. Nothing is ever
 *  executed: anything else is a FormatError naming the opcode or global. Tensors and numpy arrays are held as
 *  NdArray (a dtype, a shape, strides and a shared storage); the training library converts them to and from at::Tensor. */
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "io/pickle_value.h"

namespace pcl_hfl {
namespace io {

/** Provides the storage a torch persistent id names: (key, element type, element count) -> bytes. */
using StorageLoader =
    std::function<std::shared_ptr<ArrayStorage>(const std::string& key, ScalarType dtype, int64_t numel)>;

/** Unpickles \p size bytes. Tensors (torch's `_rebuild_tensor_v2` over persistent storages) are accepted only when
 *  \p storages is given; each storage key is loaded once and shared. \p where names the source in errors.
 *  \throws FormatError for truncated or malformed pickles, forbidden opcodes or globals, cyclic or too deep
 *  results, and views that reach outside their storage. */
PickleValue unpickle(const char* data, std::size_t size, const std::string& where,
                     const StorageLoader& storages = StorageLoader());

/** Pickles \p value as torch.save does (protocol 2); arrays become `_rebuild_tensor_v2` calls over persistent
 *  storages, numbered in order of first use and returned in \p storages (one per distinct ArrayStorage).
 *  \throws InvalidInputError for values that cannot be written (Global/Storage kinds, nesting deeper than 100,
 *  cycles, arrays sharing a storage with different dtypes). */
std::string pickle(const PickleValue& value, std::vector<std::shared_ptr<ArrayStorage>>* storages);

/** Unpickles one of the official dataset pickles (spec §6): protocol 2 to 5, plain values, bytes and bytearrays,
 *  numpy arrays (`numpy.core.numeric._frombuffer` over a little-endian `numpy.dtype` of bool, int8..64, uint8 or
 *  float16..64, C or Fortran order) as NdArray, numpy scalars (`numpy.core.multiarray.scalar`) as Bool, Int or Double,
 *  and `datasets.base_datasets.TrainingTuple` instances as Objects. numpy >= 2 spells the two numpy functions
 *  `numpy._core.…`; both spellings are accepted. No other global (no torch, no collections) is resolved.
 *  \throws FormatError as unpickle does, and for dtypes or arguments outside that set. */
PickleValue unpickleDataset(const char* data, std::size_t size, const std::string& where);

/** Pickles \p value as Python's pickle.dump(protocol=5) of the official generators would: arrays become
 *  `numpy.core.numeric._frombuffer(bytearray, numpy.dtype, shape, 'C')`, Objects `Class.__new__` + BUILD of their
 *  attributes, Bytes SHORT_BINBYTES/BINBYTES. Readable by Python with numpy (or any module providing those names).
 *  \throws InvalidInputError for Global/Storage kinds, OrderedDicts, dict attributes, non-contiguous arrays,
 *  nesting deeper than 100 or cycles. */
std::string pickleDataset(const PickleValue& value);

}  // namespace io
}  // namespace pcl_hfl
