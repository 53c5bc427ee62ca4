// SPDX-License-Identifier: BSD-3-Clause
// The main of every suite: GoogleTest's, except that a run whose every test skipped exits 77, which ctest reports as
// skipped (SKIP_RETURN_CODE in test/CMakeLists.txt) instead of passed.
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  const ::testing::UnitTest& run = *::testing::UnitTest::GetInstance();
  if (rc == 0 && run.test_to_run_count() > 0 && run.skipped_test_count() == run.test_to_run_count()) return 77;
  return rc;
}
