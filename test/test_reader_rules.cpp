// SPDX-License-Identifier: BSD-3-Clause
// The rules every reader and writer of descriptors shares (<pcl_hfl/limits.h>, validateDescriptorName), the check of
// stored FLANN structures, and the file utilities behind the tools' reliability: stale temporaries, update locks.
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>
#include <tuple>

#include <sys/file.h>
#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/limits.h>
#include <pcl_hfl/retrieval/descriptor_index.h>

#include "test_support.h"

namespace fs = std::filesystem;
using namespace pcl_hfl;
using pcl_hfl_test::TempDir;

namespace {

retrieval::DescriptorIndex randomIndex(std::size_t n, retrieval::SearchMode mode) {
  io::DescriptorSet s;
  s.descriptor_size = 16;
  s.model = {"cswp", "c", "w", "p"};
  std::mt19937 rng(3);
  std::normal_distribution<float> g;
  std::vector<float> v(16);
  for (std::size_t i = 0; i < n; ++i) {
    for (auto& x : v) x = g(rng);
    s.append("d" + std::to_string(i), v.data());
  }
  retrieval::DescriptorIndex index;
  retrieval::IndexParams p;
  p.mode = mode;
  p.kdtree_trees = 4;
  p.kmeans_branching = 4;
  index.setParams(p);
  index.add(s);
  return index;
}

}  // namespace

TEST(DescriptorNames, AreShortUtf8WithoutControlCharacters) {
  for (const std::string& ok : std::vector<std::string>{"run1/000123.pcd", "Venman/Ünïcødé ç.pcd", "a b",
                                                       "\xf0\x9f\x8c\xb2.pcd", std::string(kMaxNameBytes, 'n')})
    EXPECT_NO_THROW(io::validateDescriptorName(ok)) << ok;
  for (const std::string& bad : std::vector<std::string>{"", "a\nb", "tab\t", "\x7f",
                                                        "\xc0\xaf",          // overlong '/'
                                                        "\xed\xa0\x80",      // a UTF-16 surrogate
                                                        "\xf4\x90\x80\x80",  // beyond U+10FFFF
                                                        "\xe2\x82",          // truncated
                                                        "\x80", std::string(kMaxNameBytes + 1, 'n')}) {
    try {
      io::validateDescriptorName(bad);
      ADD_FAILURE() << "accepted a bad name of " << bad.size() << " bytes";
    } catch (const InvalidInputError& e) {
      EXPECT_LT(std::strlen(e.what()), 200u) << e.what();
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
    }
  }
}

TEST(DescriptorSets, LimitsAreEnforcedByEveryWriter) {
  io::DescriptorSet s;
  s.model = {"cswp", "c", "w", "p"};
  s.descriptor_size = static_cast<int>(kMaxDescriptorSize) + 1;
  EXPECT_THROW(s.validate(), InvalidInputError);
  s.descriptor_size = 4;
  const float v[4] = {1, 0, 0, 0};
  s.append("x", v);
  EXPECT_NO_THROW(s.validate());
  retrieval::DescriptorIndex index;
  s.names[0] = "x\ty";
  EXPECT_THROW(index.add(s), InvalidInputError);
  EXPECT_EQ(index.size(), 0u);
}

TEST(FlannStructures, EveryDamageWithAValidCrcIsAFormatError) {
  const TempDir tmp;
  for (const auto mode : {retrieval::SearchMode::kKdTree, retrieval::SearchMode::kKMeans}) {
    SCOPED_TRACE(retrieval::toString(mode));
    randomIndex(200, mode).save(tmp / "map.hfli");
    const std::string good = io::readFile(tmp / "map.hfli");
    ASSERT_EQ(retrieval::DescriptorIndex::load(tmp / "map.hfli").size(), 200u);
    // The structure section is the last before the CRC; find its length field from the end of the rows.
    const std::size_t rows_end = good.size() - 4;
    std::size_t at = 0;
    for (std::size_t pos = 0; pos + 8 < rows_end; ++pos) {
      std::uint64_t length;
      std::memcpy(&length, &good[pos], 8);
      if (length > 0 && pos + 8 + length == rows_end) at = pos;
    }
    ASSERT_GT(at, 0u);
    std::uint64_t length;
    std::memcpy(&length, &good[at], 8);
    std::mt19937 rng(9);
    int refused = 0;
    for (int trial = 0; trial < 300; ++trial) {
      std::string bad = good;
      if (trial % 3 == 0) {  // shortened by 1..16 bytes, the length fixed up
        const std::uint64_t cut = 1 + trial % 16, shorter = length - cut;
        bad.erase(at + 8 + shorter, cut);
        std::memcpy(&bad[at], &shorter, 8);
      } else {  // a few bytes flipped inside the structure
        for (int k = 0; k < 1 + trial % 4; ++k)
          bad[at + 8 + std::uniform_int_distribution<std::size_t>(0, length - 1)(rng)] ^=
              static_cast<char>(1 << (trial % 8));
      }
      pcl_hfl_test::fixTrailingCrc(bad);
      io::writeFileAtomically(tmp / "bad.hfli", bad);
      try {
        const auto index = retrieval::DescriptorIndex::load(tmp / "bad.hfli");
        const std::vector<float> q(16, 0.25f);
        for (const auto& m : index.search(q.data(), 5)) EXPECT_LT(m.id, 200u);  // loaded: then it must be sound
      } catch (const FormatError& e) {
        ++refused;
        EXPECT_NE(std::string(e.what()).find("bad.hfli"), std::string::npos) << e.what();
      }
    }
    EXPECT_GT(refused, 100);
  }
}

TEST(FlannStructures, MustAgreeWithTheIndexParameters) {
  const TempDir tmp;
  randomIndex(100, retrieval::SearchMode::kKdTree).save(tmp / "map.hfli");
  std::string bytes = io::readFile(tmp / "map.hfli");
  const std::string trees = "\"kdtree_trees\":4";
  const std::size_t at = bytes.find(trees);
  ASSERT_NE(at, std::string::npos);
  bytes[at + trees.size() - 1] = '5';
  pcl_hfl_test::fixTrailingCrc(bytes);
  io::writeFileAtomically(tmp / "other.hfli", bytes);
  try {
    retrieval::DescriptorIndex::load(tmp / "other.hfli");
    FAIL();
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("4 trees, the index parameters say 5"), std::string::npos) << e.what();
  }
}

TEST(StaleTemporaries, OnlyThoseOfGoneWritersAndOfTheGivenTargetsAreRemoved) {
  const TempDir tmp;
  pid_t gone = ::fork();
  if (gone == 0) ::_exit(0);
  ::waitpid(gone, nullptr, 0);
  const std::string dead = ".tmp." + std::to_string(gone) + ".4", live = ".tmp." + std::to_string(::getpid()) + ".0";
  for (const std::string& name : std::vector<std::string>{"a.desc" + dead, "b.desc" + dead, "a.desc" + live,
                                                         "a.desc.tmp.x.1", "a.desc", "notes.tmp.txt"})
    std::ofstream(tmp / name) << "x";
  EXPECT_EQ(io::removeStaleTemporaries(tmp.path(), {"a.desc"}), 1u);
  EXPECT_FALSE(fs::exists(tmp / ("a.desc" + dead)));
  EXPECT_TRUE(fs::exists(tmp / ("b.desc" + dead)));
  EXPECT_EQ(io::removeStaleTemporaries(tmp.path()), 1u);
  EXPECT_FALSE(fs::exists(tmp / ("b.desc" + dead)));
  for (const std::string& kept : std::vector<std::string>{"a.desc" + live, "a.desc.tmp.x.1", "a.desc", "notes.tmp.txt"})
    EXPECT_TRUE(fs::exists(tmp / kept)) << kept;
  EXPECT_EQ(io::removeStaleTemporaries(tmp / "missing"), 0u);
}

TEST(FileUpdateLock, WaitsForTheHolderAndFollowsARename) {
  const TempDir tmp;
  const std::string path = tmp / "map.hfli";
  io::writeFileAtomically(path, "old");
  std::atomic<bool> acquired{false};
  std::string seen;
  {
    auto held = std::make_unique<io::FileUpdateLock>(path);
    std::thread waiter([&] {
      io::FileUpdateLock lock(path);
      acquired = true;
      seen = io::readFile(path);
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    EXPECT_FALSE(acquired) << "acquired while another holder had the lock";
    io::writeFileAtomically(path, "new");  // the holder replaces the file, then releases
    held.reset();
    while (!acquired) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    // The waiter holds the lock of the file the path names now.
    const int fd = ::open(path.c_str(), O_RDONLY);
    EXPECT_NE(::flock(fd, LOCK_EX | LOCK_NB), 0);
    ::close(fd);
    waiter.join();
  }
  EXPECT_EQ(seen, "new");
}

// JSON integers of .desc and .hfli metadata (found by fuzz_descriptor_file): nlohmann's get<int>() casts any number,
// so a crc32 of 7.1e40 was undefined behaviour, a dimension of 16.5 read as 16 and a seed of -1 as 4294967295.
TEST(JsonMetadata, IntegerFieldsHoldIntegersOfTheirType) {
  const TempDir tmp;
  const auto expectRefused = [](const std::string& path, const std::string& field, const auto& read) {
    std::string what;
    try {
      read();
    } catch (const FormatError& e) {
      what = e.what();
    }
    EXPECT_NE(what.find(path), std::string::npos) << field << ": " << what;
    EXPECT_NE(what.find("'" + field + "' is not an integer"), std::string::npos) << field << ": " << what;
  };
  const std::string index_path = tmp / "map.hfli";
  randomIndex(20, retrieval::SearchMode::kExact).save(index_path);
  const std::string index_bytes = io::readFile(index_path);
  // Replacements of the same length: the metadata's length field stays right, the trailing CRC is fixed up.
  for (const auto& [from, to, field] : {std::make_tuple("\"checks\":256", "\"checks\":9e9", "checks"),
                                         std::make_tuple("\"seed\":42", "\"seed\":-1", "seed")}) {
    std::string bytes = index_bytes;
    const auto at = bytes.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    bytes.replace(at, std::strlen(from), to);
    pcl_hfl_test::fixTrailingCrc(bytes);
    io::writeFileAtomically(index_path, bytes);
    expectRefused(index_path, field, [&] { retrieval::DescriptorIndex::load(index_path); });
  }
  io::DescriptorSet set;
  set.descriptor_size = 16;
  set.model = {"cswp", "c", "w", "p"};
  const std::vector<float> v(16, 0.25f);
  set.append("a", v.data());
  const std::string desc_path = tmp / "set.desc";
  io::writeDescriptorFile(desc_path, set, io::DescriptorFileFormat::kPcd);
  const std::string desc_bytes = io::readFile(desc_path);
  for (const auto& [from, to, field] : {std::make_tuple("\"dim\":16", "\"dim\":16.5", "dim"),
                                         std::make_tuple("\"version\":1", "\"version\":-1", "version")}) {
    std::string bytes = desc_bytes;
    const auto at = bytes.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    io::writeFileAtomically(desc_path, bytes.replace(at, std::strlen(from), to));
    expectRefused(desc_path, field, [&] { io::readDescriptorFile(desc_path); });
  }
  std::string bytes = desc_bytes;
  const auto crc_at = bytes.find("\"crc32\":");
  ASSERT_NE(crc_at, std::string::npos);
  const auto crc_end = bytes.find_first_of(",}", crc_at);
  io::writeFileAtomically(desc_path, bytes.replace(crc_at, crc_end - crc_at, "\"crc32\":7.1e40"));
  expectRefused(desc_path, "crc32", [&] { io::readDescriptorFile(desc_path); });
}

// FLANN's header holds its data and index types as enums: a value outside them, compared as the enum, was undefined
// behaviour (found by fuzz_index under UBSan; without UBSan the comparison happened to refuse it). Such a header is
// refused by its integer value.
TEST(FlannStructures, HeaderTypesOutsideTheirEnumsAreRefused) {
  const TempDir tmp;
  randomIndex(50, retrieval::SearchMode::kKdTree).save(tmp / "map.hfli");
  const std::string good = io::readFile(tmp / "map.hfli");
  const std::size_t signature = good.find("FLANN_INDEX_v1.1");
  ASSERT_NE(signature, std::string::npos);
  // IndexHeaderStruct: signature[24], version[16], then data_type and index_type, 32 bits each.
  for (const std::size_t field : {std::size_t(40), std::size_t(44)}) {
    std::string bad = good;
    const std::int32_t value = 1763730805;
    std::memcpy(&bad[signature + field], &value, sizeof(value));
    pcl_hfl_test::fixTrailingCrc(bad);
    io::writeFileAtomically(tmp / "bad.hfli", bad);
    try {
      retrieval::DescriptorIndex::load(tmp / "bad.hfli");
      ADD_FAILURE() << "field at " << field << " accepted";
    } catch (const FormatError& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("not over float32 rows") != std::string::npos || what.find("not a kdtree structure") != std::string::npos)
          << what;
    }
  }
}
