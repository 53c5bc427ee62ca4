// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: the official dataset pickles (datasets::readEvaluationPickle, datasets::readTrainingPickle) on
// any bytes; what the training reader accepts keeps its promise (ids 0..n-1, neighbours in range).
#include <pcl_hfl/datasets/official_pickles.h>

#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = pcl_hfl_fuzz::inputFile(data, size, ".pickle");
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] { pcl_hfl::datasets::readEvaluationPickle(path); });
  pcl_hfl_fuzz::expectOnlyTypedErrors([&] {
    const auto tuples = pcl_hfl::datasets::readTrainingPickle(path);
    const auto n = static_cast<std::int64_t>(tuples.size());
    for (std::int64_t i = 0; i < n; ++i) {
      const auto& t = tuples[static_cast<std::size_t>(i)];
      if (t.id != i) std::abort();
      for (const auto* list : {&t.positives, &t.non_negatives})
        for (const std::int64_t j : *list)
          if (j < 0 || j >= n) std::abort();
    }
  });
  return 0;
}
