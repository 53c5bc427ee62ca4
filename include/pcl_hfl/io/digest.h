// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file digest.h Content digests that identify configs and weights in descriptor files (not a security hash). */
#include <string>

namespace pcl_hfl {
namespace io {

/** 64-bit FNV-1a of \p bytes as 16 lowercase hex digits (config digests: short strings). */
std::string digestHex(const std::string& bytes);

/** Versioned digest of a file's content: "xxh3-64:" + 16 lowercase hex digits of XXH3-64 (seed 0), read in a
 *  streamed pass of 1 MiB blocks. Weights files are ~140 MB: FNV-1a is byte-serial (one dependent multiply per
 *  byte, ~0.3 s), XXH3 hashes 8+ bytes per cycle; the stream keeps the file out of the heap. The prefix names the
 *  function, so an identity never silently changes meaning (pcl_hfl <= 0.2 wrote bare FNV-1a hex of the file).
 *  An unchanged file (same device, inode, size and modification time) is hashed once per process.
 *  \throws IOError. */
std::string digestFileHex(const std::string& path);

}  // namespace io
}  // namespace pcl_hfl
