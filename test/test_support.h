#pragma once
// Helpers shared by the test suites: where ../shared is, and skipping cleanly without it.
#include <string>
#include <sys/stat.h>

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

}  // namespace pcl_hfl_test

/** Skip the current test when ../shared (or a path below it) is missing. */
#define PCL_HFL_REQUIRE_SHARED(rel)                                                           \
  do {                                                                                        \
    if (pcl_hfl_test::sharedDir().empty() || !pcl_hfl_test::pathExists(pcl_hfl_test::sharedDir() + "/" + (rel))) \
      GTEST_SKIP() << "../shared/" << (rel) << " is absent: skipping (needs the shared fixtures/data)"; \
  } while (0)
