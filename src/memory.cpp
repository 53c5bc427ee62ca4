// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/memory.h>

#include <climits>
#include <cstdint>
#include <cstdlib>
#include <mutex>

#if defined(__GLIBC__)
#include <dlfcn.h>
#include <malloc.h>
#include <sys/mman.h>
#endif

#if defined(__SANITIZE_ADDRESS__)
#define PCL_HFL_FOREIGN_MALLOC 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer)
#define PCL_HFL_FOREIGN_MALLOC 1
#endif
#endif

namespace pcl_hfl {

bool reserveHugePageHeap(std::size_t bytes) {
#if defined(__GLIBC__) && !defined(PCL_HFL_FOREIGN_MALLOC)
  static std::once_flag once;
  static bool reserved = false;
  std::call_once(once, [bytes] {
    // jemalloc (the tools that run the network link it) replaced glibc's malloc: mallopt would tune a heap nobody
    // uses, and the reservation would be a 1 GiB block of jemalloc's.
    if (dlsym(RTLD_DEFAULT, "mallctl")) return;
    // glibc serves blocks above its (adaptive) mmap threshold with mmap and trims the heap's top beyond 128 KiB:
    // either way the memory goes back to the system and faults in again, 4 KiB at a time, the next time the network
    // allocates it. 32 MiB is the largest threshold glibc accepts; the trim threshold is kept above the reservation.
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, INT_MAX);
    // One arena: the inference kernels' worker threads allocate their block buffers (and oneDNN its packing space)
    // from this heap too, instead of each holding an arena of its own outside it (+9 MB resident on 2 threads).
    mallopt(M_ARENA_MAX, 1);
    // One block taken from the heap (mmap off for this call) and freed again leaves the heap's top that large.
    mallopt(M_MMAP_MAX, 0);
    void* block = std::malloc(bytes);
    mallopt(M_MMAP_MAX, 65536);  // glibc's default
    if (!block) return;
    const std::uintptr_t huge = std::uintptr_t(2) << 20;
    const std::uintptr_t first = (reinterpret_cast<std::uintptr_t>(block) + huge - 1) & ~(huge - 1);
    const std::uintptr_t last = (reinterpret_cast<std::uintptr_t>(block) + bytes) & ~(huge - 1);
    // Only a hint: where transparent huge pages are off the kernel refuses it and the heap keeps 4 KiB pages.
    if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
    std::free(block);
    reserved = true;
  });
  return reserved;
#else
  (void)bytes;
  return false;
#endif
}

}  // namespace pcl_hfl
