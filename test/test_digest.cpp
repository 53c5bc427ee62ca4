// SPDX-License-Identifier: BSD-3-Clause
// Content digests of the model identity: the versioned XXH3-64 file digest (values fixed across versions, the same
// whatever the block boundaries of the streamed pass) and the FNV-1a config digest.
#include <cstdio>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <xxhash.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/digest.h>

#include "test_support.h"

namespace {

void writeBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(Digest, FileDigestIsVersionedXxh3) {
  pcl_hfl_test::TempDir tmp;
  writeBytes(tmp.file("empty"), "");
  writeBytes(tmp.file("short"), "pcl_hfl weights");
  // Reference values of XXH3_64bits (seed 0) from libxxhash itself: an identity written today matches tomorrow.
  EXPECT_EQ(pcl_hfl::io::digestFileHex(tmp.file("empty")), "xxh3-64:2d06800538d394c2");
  EXPECT_EQ(pcl_hfl::io::digestFileHex(tmp.file("short")), "xxh3-64:07e6bbe0bfb7935d");
}

TEST(Digest, StreamedPassEqualsOneShotHash) {
  // 3 MiB: several 1 MiB read blocks.
  std::string big(std::size_t(3) << 20, '\0');
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<char>(i * 7 + 1);
  pcl_hfl_test::TempDir tmp;
  writeBytes(tmp.file("big"), big);
  // The one-shot hash of libxxhash itself over the whole buffer, independent of the streamed pass.
  char expected[32];
  std::snprintf(expected, sizeof(expected), "xxh3-64:%016llx",
                static_cast<unsigned long long>(XXH3_64bits(big.data(), big.size())));
  EXPECT_EQ(pcl_hfl::io::digestFileHex(tmp.file("big")), expected);
  EXPECT_EQ(std::string(expected), "xxh3-64:985598dc058f0334");  // and the value identities were written with
}

TEST(Digest, ChangedFileIsHashedAgain) {
  pcl_hfl_test::TempDir tmp;
  const std::string path = tmp.file("w.pth");
  writeBytes(path, "pcl_hfl weights");
  const std::string first = pcl_hfl::io::digestFileHex(path);
  EXPECT_EQ(pcl_hfl::io::digestFileHex(path), first);  // remembered
  writeBytes(path, "");  // another size: not the remembered file
  EXPECT_EQ(pcl_hfl::io::digestFileHex(path), "xxh3-64:2d06800538d394c2");
}

TEST(Digest, MissingFileThrows) {
  EXPECT_THROW(pcl_hfl::io::digestFileHex("/nonexistent/w.pth"), pcl_hfl::IOError);
}

TEST(Digest, ConfigDigestIsFnv1a) {
  // Config digests keep FNV-1a (short strings), so identities of configs did not change.
  EXPECT_EQ(pcl_hfl::io::digestHex(""), "cbf29ce484222325");
  EXPECT_EQ(pcl_hfl::io::digestHex("a"), "af63dc4c8601ec8c");
}

}  // namespace
