// SPDX-License-Identifier: BSD-3-Clause
// Process-wide runtime settings the tools rely on: the heap (pcl_hfl/memory.h) and the BLAS (pcl_hfl/threading.h).
#include <pcl_hfl/memory.h>
#include <pcl_hfl/threading.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <malloc.h>

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitizerMalloc = true;
#else
constexpr bool kSanitizerMalloc = false;
#endif

constexpr std::size_t kMiB = std::size_t(1) << 20;

/** VmFlags of the mapping that contains \p address (/proc/self/smaps), or "" if none does. */
std::string vmFlagsAt(const void* address) {
  std::ifstream smaps("/proc/self/smaps");
  const auto a = reinterpret_cast<std::uintptr_t>(address);
  bool inside = false;
  for (std::string line; std::getline(smaps, line);) {
    unsigned long first = 0, last = 0;
    char dash = 0;
    if (std::sscanf(line.c_str(), "%lx%c%lx", &first, &dash, &last) == 3 && dash == '-')
      inside = first <= a && a < last;
    else if (inside && line.rfind("VmFlags:", 0) == 0)
      return line;
  }
  return "";
}

TEST(Memory, ReservedHeapKeepsLargeBlocksAndFreedMemory) {
  if (kSanitizerMalloc) GTEST_SKIP() << "the sanitizer's allocator replaces glibc's: nothing to reserve";
  ASSERT_TRUE(pcl_hfl::reserveHugePageHeap(256 * kMiB));
  const struct mallinfo2 reserved = mallinfo2();
  EXPECT_GE(reserved.arena, 256 * kMiB);
  EXPECT_GE(reserved.fordblks, 250 * kMiB);  // the reservation is free heap, not resident memory in use

  // A 24 MiB block (above glibc's default mmap threshold) comes from the heap, and freeing it trims nothing.
  auto* block = static_cast<char*>(std::malloc(24 * kMiB));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, 24 * kMiB);
  EXPECT_EQ(mallinfo2().hblks, reserved.hblks);
  if (std::ifstream("/sys/kernel/mm/transparent_hugepage/enabled"))
    EXPECT_NE(vmFlagsAt(block + 12 * kMiB).find(" hg"), std::string::npos) << vmFlagsAt(block + 12 * kMiB);
  std::free(block);
  EXPECT_EQ(mallinfo2().arena, reserved.arena);

  // Once per process: a second call reports the same and grows nothing.
  EXPECT_TRUE(pcl_hfl::reserveHugePageHeap(512 * kMiB));
  EXPECT_EQ(mallinfo2().arena, reserved.arena);
}

TEST(Runtime, BlasDescriptionNamesOpenBlasKernelsAndTheirOverride) {
  // scripts/install_deps.sh installs OpenBLAS (libopenblas0-pthread) as the system BLAS.
  const char* forced = std::getenv("OPENBLAS_CORETYPE");
  const std::string d = pcl_hfl::blasDescription();
  ASSERT_EQ(d.rfind("OpenBLAS, ", 0), 0u) << d;
  EXPECT_NE(d.find(" kernels"), std::string::npos) << d;
  EXPECT_EQ(d.find("OPENBLAS_CORETYPE") != std::string::npos, forced != nullptr && *forced != 0) << d;
}

}  // namespace
