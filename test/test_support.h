#pragma once
// Helpers shared by the test suites: where ../shared is, and skipping cleanly without it.
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <sys/stat.h>
#include <sys/wait.h>

#include <gtest/gtest.h>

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

/** A fresh directory under /tmp (tests write only to temporary directories). */
inline std::string tempDir() {
  char tmpl[] = "/tmp/pcl_hfl_test_XXXXXX";
  const char* d = mkdtemp(tmpl);
  if (!d) throw std::runtime_error("mkdtemp failed");
  return d;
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

}  // namespace pcl_hfl_test

/** Skip the current test when ../shared (or a path below it) is missing. */
#define PCL_HFL_REQUIRE_SHARED(rel)                                                           \
  do {                                                                                        \
    if (pcl_hfl_test::sharedDir().empty() || !pcl_hfl_test::pathExists(pcl_hfl_test::sharedDir() + "/" + (rel))) \
      GTEST_SKIP() << "../shared/" << (rel) << " is absent: skipping (needs the shared fixtures/data)"; \
  } while (0)
