// SPDX-License-Identifier: BSD-3-Clause
// The heap a map's names cost (docs/scale.md): DescriptorIndex's NameTable (one character buffer, offsets and an
// open-addressing hash of rows) against a vector of strings with a map from name to row (what the index held
// before), on the same names, in one run: heap in use (mallinfo2) per name, time to add them all, time per lookup.
//
// Usage: bench_names [--rows N (default 10000000)]
#include <malloc.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unordered_map>
#include <vector>

#include "retrieval/name_table.h"

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
double heapBytes() { return double(mallinfo2().uordblks + mallinfo2().hblkhd); }

// Names like a large map's submap files (29 characters).
std::string nameOf(std::size_t i) {
  char name[64];
  std::snprintf(name, sizeof name, "region_%03zu/run_%02zu/%08zu.pcd", i / 1000000, (i / 10000) % 100, i);
  return name;
}

template <typename Add, typename Find>
void measure(const char* what, std::size_t n, Add add, Find find) {
  const double h0 = heapBytes();
  auto t = Clock::now();
  for (std::size_t i = 0; i < n; ++i) add(nameOf(i), i);
  const double add_s = since(t), bytes = heapBytes() - h0;
  std::size_t found = 0;
  const std::size_t lookups = 1000000;
  std::vector<std::string> probe;
  for (std::size_t j = 0; j < lookups; ++j) probe.push_back(nameOf((j * 2654435761u) % n));
  t = Clock::now();
  for (const auto& p : probe) found += find(p) ? 1 : 0;
  const double find_ns = since(t) * 1e9 / double(lookups);
  std::printf("%-34s %8.1f B per name  add %6.2f s  lookup %6.1f ns  (%zu of %zu found)\n", what, bytes / double(n),
              add_s, find_ns, found, lookups);
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t n = 10000000;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--rows") && i + 1 < argc) n = std::strtoull(argv[++i], nullptr, 10);
    else {
      std::fprintf(stderr, "usage: bench_names [--rows N]\n");
      return 2;
    }
  }
  std::printf("bench_names: %zu names of %zu characters\n", n, nameOf(0).size());
  {
    // As DescriptorIndex::load fills it: the count and the characters known up front.
    pcl_hfl::retrieval::detail::NameTable table;
    measure("NameTable, loaded", n,
            [&](const std::string& s, std::size_t i) {
              if (i == 0) table.reserve(n, n * s.size());
              table.push_back(s);
            },
            [&](const std::string& s) { return table.find(s).has_value(); });
  }
  {
    // As add() grows it, one scan at a time.
    pcl_hfl::retrieval::detail::NameTable table;
    measure("NameTable, grown one by one", n, [&](const std::string& s, std::size_t) { table.push_back(s); },
            [&](const std::string& s) { return table.find(s).has_value(); });
  }
  {
    std::vector<std::string> names;
    std::unordered_map<std::string, std::size_t> rows;
    measure("vector<string> + unordered_map", n,
            [&](const std::string& s, std::size_t i) {
              names.push_back(s);
              rows.emplace(s, i);
            },
            [&](const std::string& s) { return rows.count(s) > 0; });
  }
  return 0;
}
