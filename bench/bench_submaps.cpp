// SPDX-License-Identifier: BSD-3-Clause
// Submap generation throughput and memory: writes a synthetic forest map of the requested size as one binary PCD
// (streamed: the map is never held in memory here either), then retiles it and cuts aerial submaps over a strip,
// printing submaps/s, inputs read, the most input points held at once and the peak RSS after each phase.
//
// usage: bench_submaps OUT_DIR [--size-m 1200] [--ground-step 0.5] [--strip-m 100] [--spacing 10] [--threads N]
//   e.g. build/bench/bench_submaps /tmp/bench_submaps --size-m 1200 --strip-m 100 --threads 2
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <pcl_hfl/datasets/submap_generator.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/threading.h>

namespace {

double seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

double peakRssMib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Ground on a `step` grid over size x size m (gentle relief) and a tree (300 points: a trunk and a crown of 2.5 m
// radius) per 4 x 4 m cell, in UTM-like coordinates: ~30k points per 30 m submap after CSF and 0.8 m voxels, about
// what CS-Wild-Places' aerial submaps hold. Written one row at a time.
std::size_t writeForest(const std::string& path, double size, double step) {
  const double x0 = 512000.0, y0 = 6950000.0;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const auto ground = [](double x, double y) { return 20.0 + 3.0 * std::sin(x / 90.0) + 2.0 * std::cos(y / 70.0); };
  const long cells = static_cast<long>(size / step);
  const double cell = 4.0;
  const int per_tree = 300;
  const long trees = static_cast<long>(size / cell);
  const std::size_t n = static_cast<std::size_t>(cells) * cells + static_cast<std::size_t>(trees) * trees * per_tree;
  std::ofstream out(path, std::ios::binary);
  out << "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << n
      << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n << "\nDATA binary\n";
  std::vector<double> row;
  for (long i = 0; i < cells; ++i) {
    row.clear();
    for (long j = 0; j < cells; ++j) {
      const double x = i * step + 0.3 * step * u(rng), y = j * step + 0.3 * step * u(rng);
      row.insert(row.end(), {x0 + x, y0 + y, ground(x, y) + 0.05 * u(rng)});
    }
    out.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(double)));
  }
  for (long i = 0; i < trees; ++i) {
    row.clear();
    for (long j = 0; j < trees; ++j) {
      const double x = cell * i + (cell - 2.5) * u(rng) + 1.25, y = cell * j + (cell - 2.5) * u(rng) + 1.25;
      const double h = 5.0 + 15.0 * u(rng);
      for (int k = 0; k < per_tree; ++k) {
        const double a = 2.0 * M_PI * u(rng), r = (k % 3 == 0) ? 0.3 : 2.5 * u(rng);  // trunk and crown
        row.insert(row.end(), {x0 + x + r * std::cos(a), y0 + y + r * std::sin(a),
                               ground(x, y) + (k % 3 == 0 ? h * u(rng) : h * (0.6 + 0.4 * u(rng)))});
      }
    }
    out.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(double)));
  }
  return n;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_submaps OUT_DIR [--size-m 1200] [--ground-step 0.5] [--strip-m 100] "
                         "[--spacing 10] [--threads N]\n");
    return 2;
  }
  const std::string dir = argv[1];
  double size = 1200, step = 0.5, strip = 100, spacing = 10;
  int threads = 0;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    const double v = std::atof(argv[i + 1]);
    if (a == "--size-m") size = v;
    else if (a == "--ground-step") step = v;
    else if (a == "--strip-m") strip = v;
    else if (a == "--spacing") spacing = v;
    else if (a == "--threads") threads = static_cast<int>(v);
    else { std::fprintf(stderr, "unknown option %s\n", a.c_str()); return 2; }
  }
  pcl_hfl::setNumThreads(threads);
  std::filesystem::create_directories(dir);
  const std::string map_path = dir + "/forest.pcd";
  auto t = std::chrono::steady_clock::now();
  const std::size_t n = writeForest(map_path, size, step);
  const double file_mib = std::filesystem::file_size(map_path) / 1048576.0;
  std::printf("map: %.0f x %.0f m, %zu points, %.0f MiB (float64 PCD), written in %.1f s; peak RSS %.0f MiB\n", size,
              size, n, file_mib, seconds(t), peakRssMib());

  t = std::chrono::steady_clock::now();
  double cpu = cpuSeconds();
  const pcl_hfl::datasets::TiledMap map = pcl_hfl::datasets::retileMap({map_path}, dir + "/tiles", 100.0);
  std::printf("retile (100 m tiles): %zu tiles in %.1f s (%.1f CPU s, %.2f M points/s); peak RSS %.0f MiB\n",
              map.tiles.size(), seconds(t), cpuSeconds() - cpu, n / 1e6 / seconds(t), peakRssMib());

  pcl_hfl::datasets::SubmapGenerator::Options config;
  config.output_dir = dir + "/aerial";
  pcl_hfl::datasets::AerialGrid grid;
  grid.spacing = spacing;
  const Eigen::Vector4d b = map.bounds();
  const double mid = 0.5 * (b[1] + b[3]);  // a strip across the middle of the map
  grid.regions = {pcl_hfl::datasets::Region::box(b[0], mid, b[2], mid + strip)};
  t = std::chrono::steady_clock::now();
  cpu = cpuSeconds();
  const auto r = pcl_hfl::datasets::SubmapGenerator(config).generateAerial(map, grid);
  const double wall = seconds(t);
  std::printf("aerial submaps (%.0f m strip, %.0f m grid, %d threads): %zu planned, %zu written, dropped %zu empty, "
              "%zu after CSF, %zu after voxels, in %.1f s = %.2f submaps/s (%.1f CPU s = %.2f submaps per CPU s); %zu "
              "tiles read, at most %zu input points held (%.1f%% of the map); peak RSS %.0f MiB\n",
              strip, spacing, pcl_hfl::getNumThreads(), r.planned, r.written, r.empty, r.too_few_after_ground,
              r.too_few_after_voxels, wall, r.planned / wall, cpuSeconds() - cpu,
              r.planned / (cpuSeconds() - cpu), r.inputs_loaded, r.peak_points_held, 100.0 * r.peak_points_held / n,
              peakRssMib());
  return 0;
}
