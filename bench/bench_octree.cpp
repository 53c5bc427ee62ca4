// SPDX-License-Identifier: BSD-3-Clause
// Benchmark: preprocessing + octree + neighbour tables (+ window partitions) for one cloud, median of N runs.
// Usage: bench_octree [cloud.pcd ...] [--depth D] [--runs N] [--no-normalize] [--cylindrical] [--patch K]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/octree/window_partition.h>
#include <pcl_hfl/threading.h>

int main(int argc, char** argv) {
  std::vector<std::string> files;
  int depth = 7, runs = 50, patch = 64;
  pcl_hfl::PreprocessingOptions opts;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--depth" && i + 1 < argc) depth = std::atoi(argv[++i]);
    else if (a == "--runs" && i + 1 < argc) runs = std::atoi(argv[++i]);
    else if (a == "--patch" && i + 1 < argc) patch = std::atoi(argv[++i]);
    else if (a == "--no-normalize") opts.normalize = false;
    else if (a == "--cylindrical") opts.coordinates = pcl_hfl::CoordinateSystem::Cylindrical;
    else if (a == "-h" || a == "--help") {
      std::printf("usage: %s cloud.pcd... [--depth 7] [--runs 50] [--patch 64] [--no-normalize] [--cylindrical]\n",
                  argv[0]);
      return 0;
    } else files.push_back(a);
  }
  if (files.empty()) {
    std::fprintf(stderr, "bench_octree: give at least one .pcd\n");
    return 2;
  }
  const int threads = pcl_hfl::setNumThreads(0);
  std::printf("threads=%d depth=%d runs=%d (median; preprocessing + octree + neighbour tables + window partitions)\n",
              threads, depth, runs);
  for (const auto& f : files) {
    const auto loaded = pcl_hfl::io::loadPointsPCD(f);
    std::vector<double> total, prep, build, windows;
    std::size_t leaves = 0;
    const auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    pcl_hfl::Octree octree(depth);  // reused across runs, as a describe loop does
    for (int r = 0; r < runs; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      std::vector<pcl_hfl::PointMatrix> batch{pcl_hfl::preparePoints(loaded.points, opts)};
      const auto t1 = std::chrono::steady_clock::now();
      octree.build(batch);
      const auto t2 = std::chrono::steady_clock::now();
      for (int d = depth - 2; d >= depth - 5 && d >= 2; --d) pcl_hfl::computeWindowPartition(octree, d, patch, 4);
      const auto t3 = std::chrono::steady_clock::now();
      total.push_back(ms(t0, t3));
      prep.push_back(ms(t0, t1));
      build.push_back(ms(t1, t2));
      windows.push_back(ms(t2, t3));
      leaves = octree.getLevel(depth).size();
    }
    const auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    std::printf("%s: %lld points, %zu leaves: median %.2f ms (preprocess %.2f, octree+neighbours %.2f, windows "
                "%.2f; min total %.2f)\n",
                f.c_str(), static_cast<long long>(loaded.points.rows()), leaves, median(total), median(prep),
                median(build), median(windows), *std::min_element(total.begin(), total.end()));
  }
  return 0;
}
