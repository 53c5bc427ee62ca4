// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file torch_archive.h torch.save's file layout (.pth/.ckpt): a zip archive holding data.pkl and one record per
 *  tensor storage. Read and written without LibTorch; the inference library copies the arrays into its weights, the training
 *  library views them as tensors. */
#include <string>

#include "io/pickle.h"

namespace pcl_hfl {
namespace io {

/** Reads a torch.save archive (any top folder name) and unpickles its data.pkl, reading each tensor storage once
 *  (tensors that share a storage in the file share it in memory). Every record's CRC-32 is verified. Each storage is
 *  read (pread, not mapped) into a heap buffer of its own, which lives as long as the arrays over it: they may be
 *  kept (the network's weights use float32 ones in place), and the file may change afterwards.
 *  \throws IOError if the file cannot be read, FormatError if it is not a torch archive, is truncated or corrupt,
 *  or uses an opcode/global outside the whitelist. */
PickleValue loadTorchArchive(const std::string& path);

/** Writes `value` the way torch.save does (zip, protocol 2, one record per storage, "archive/" folder, little
 *  endian), atomically. \throws InvalidInputError for values that cannot be pickled, IOError on write failure. */
void saveTorchArchive(const std::string& path, const PickleValue& value);

}  // namespace io
}  // namespace pcl_hfl
