// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file memory.h Process-wide heap settings for running the network. */
#include <cstddef>

namespace pcl_hfl {

/** Grows the main heap by \p bytes once (address space only: nothing is resident until used), marks that range for
 *  transparent huge pages and keeps freed memory in the heap, for blocks of up to 32 MiB, instead of handing it back
 *  to the system. The network's parameters and tensors then fault in 2 MiB pages instead of 4 KiB ones, and are not
 *  faulted in again for the next cloud: loading the full-size weights and the first forward are 0.3-0.5 s faster
 *  (docs/benchmarks.md). Threads share this one heap (glibc's per-thread arenas are turned off). Process-wide, so the library never calls it itself: the tools that run the network do, and
 *  a program may, once, before it loads a model. Later calls do nothing.
 *  \return whether the heap was set up; false where it cannot be (not glibc, a sanitizer's allocator, another allocator
 *          such as jemalloc in place of glibc's, no address space for the heap to grow), and then nothing changed. */
bool reserveHugePageHeap(std::size_t bytes = std::size_t(1) << 30);

}  // namespace pcl_hfl
