// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Helpers shared by the test suites: where ../shared is, and skipping cleanly without it.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>
#include <sys/stat.h>
#include <sys/wait.h>

#include <gtest/gtest.h>
#include <zlib.h>

namespace pcl_hfl_test {

inline bool pathExists(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0;
}

/** ../shared beside the checkout, or "" when absent. */
inline std::string sharedDir() {
  const std::string dir = PCL_HFL_SHARED_DIR;
  return pathExists(dir + "/fixtures") || pathExists(dir + "/data") ? dir : std::string();
}

/** A fresh directory under /tmp, removed with its content when it goes out of scope (tests write only to
 *  temporary directories). */
class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/pcl_hfl_test_XXXXXX";
    const char* d = ::mkdtemp(tmpl);
    if (!d) throw std::runtime_error("mkdtemp failed");
    path_ = d;
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }
  std::string operator/(const std::string& name) const { return file(name); }

 private:
  std::string path_;
};

/** Rewrites the trailing CRC-32 of a pcl_hfl file (index, descriptors) so that damage inside it reaches the parser
 *  instead of the checksum check. */
inline void fixTrailingCrc(std::string& bytes) {
  const auto crc = static_cast<std::uint32_t>(
      ::crc32(0, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size() - 4)));
  std::memcpy(&bytes[bytes.size() - 4], &crc, 4);
}

/** Run a shell command; returns its stdout, and its exit code in *exit_code (-1 if it did not exit normally). */
inline std::string runCommand(const std::string& cmd, int* exit_code) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  char buf[4096];
  while (p && fgets(buf, sizeof(buf), p)) out += buf;
  const int status = p ? pclose(p) : -1;
  *exit_code = status != -1 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

inline bool pythonAvailable() {
  int rc = -1;
  runCommand("python3 -c pass 2>/dev/null", &rc);
  return rc == 0;
}

/** Runs test/torch_archive_check.py (torch.load's reading and layout checks, in plain Python) on \p path: its JSON
 *  summary or its error, and its exit code in *exit_code. */
inline std::string checkTorchArchive(const std::string& path, int* exit_code) {
  return runCommand("python3 '" + std::string(PCL_HFL_SOURCE_DIR) + "/test/torch_archive_check.py' '" + path + "' 2>&1",
                    exit_code);
}

}  // namespace pcl_hfl_test

/** Skip the current test when ../shared is not beside the checkout; where it is, a missing path below it fails
 *  the test (a renamed fixture must not turn a check into a skip). */
#define PCL_HFL_REQUIRE_SHARED(rel)                                                                          \
  do {                                                                                                       \
    if (pcl_hfl_test::sharedDir().empty())                                                                   \
      GTEST_SKIP() << "../shared is absent: skipping (needs the shared fixtures/data: ../shared/" << (rel) << ")"; \
    if (!pcl_hfl_test::pathExists(pcl_hfl_test::sharedDir() + "/" + (rel)))                                   \
      FAIL() << "../shared is there but lacks " << (rel);                                                    \
  } while (0)

/** Checks \p path with torch_archive_check.py; without python3 it says so and checks nothing (the test goes on). */
#define PCL_HFL_EXPECT_TORCH_LOADABLE(path, expected_fragment)                                   \
  do {                                                                                           \
    if (!pcl_hfl_test::pythonAvailable()) {                                                      \
      ADD_FAILURE() << "python3 is absent: the torch.load check of " << (path) << " cannot run "  \
                       "(scripts/install_deps.sh installs python3 with the test dependencies)";   \
      break;                                                                                     \
    }                                                                                            \
    int check_rc = -1;                                                                           \
    const std::string summary = pcl_hfl_test::checkTorchArchive((path), &check_rc);              \
    EXPECT_EQ(check_rc, 0) << summary;                                                           \
    EXPECT_NE(summary.find(expected_fragment), std::string::npos) << summary;                   \
  } while (0)
