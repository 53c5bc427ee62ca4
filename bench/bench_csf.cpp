// SPDX-License-Identifier: BSD-3-Clause
// Cloth Simulation Filter on the reference fixtures: median wall and CPU time of ClothSimulationFilter::filter next
// to the reference's recorded CPU time, label agreement with the reference, and ISPRS scores against the ground truth.
//
// usage: bench_csf SHARED_DIR [--runs N] [--threads N] [--case NAME] [--setting NAME] [--batch-threads N]
//   e.g. build/bench/bench_csf ../shared --runs 5 --threads 2 --batch-threads 2
// --batch-threads N then filters every selected (case, setting) once more, N clouds at a time with one thread each
// (how pcl_hfl_dataset runs many clouds: each cloth serial, so the reference labels), and compares the total wall
// time with the sum of the reference's single-threaded times.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/cloth_simulation_filter.h>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

std::vector<std::uint8_t> loadLabels(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::uint8_t> labels;
  int v;
  while (in >> v) labels.push_back(static_cast<std::uint8_t>(v));
  return labels;
}

struct Isprs {
  double type1 = 0, type2 = 0, total = 0, kappa = 0;
};

// Type I = rejected ground / ground, type II = accepted object / object (as the fixtures' compare_labels.py).
Isprs isprs(const std::vector<std::uint8_t>& pred, const std::vector<std::uint8_t>& gt) {
  double tp = 0, fp = 0, fn = 0, tn = 0;
  for (std::size_t k = 0; k < gt.size(); ++k) {
    if (pred[k] && gt[k]) ++tp;
    else if (pred[k]) ++fp;
    else if (gt[k]) ++fn;
    else ++tn;
  }
  const double n = static_cast<double>(gt.size());
  const double po = (tp + tn) / n;
  const double pe = ((tp + fp) * (tp + fn) + (fn + tn) * (fp + tn)) / (n * n);
  return {100 * fn / (tp + fn), 100 * fp / (fp + tn), 100 * (fp + fn) / n, (po - pe) / (1 - pe)};
}

int usage() {
  std::fprintf(stderr,
               "usage: bench_csf SHARED_DIR [--runs N] [--threads N] [--case NAME] [--setting NAME] [--batch-threads N]\n"
               "  e.g. build/bench/bench_csf ../shared --runs 5 --threads 2 --batch-threads 2\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") return usage();
  const std::string shared = argv[1];
  int runs = 3;
  unsigned threads = 0;
  int batch_threads = 0;
  std::string only_case, only_setting;
  for (int a = 2; a < argc; ++a) {
    const std::string opt = argv[a];
    if (a + 1 >= argc) return usage();
    if (opt == "--runs") runs = std::max(1, std::atoi(argv[++a]));
    else if (opt == "--threads") threads = static_cast<unsigned>(std::atoi(argv[++a]));
    else if (opt == "--case") only_case = argv[++a];
    else if (opt == "--setting") only_setting = argv[++a];
    else if (opt == "--batch-threads") batch_threads = std::max(0, std::atoi(argv[++a]));
    else return usage();
  }
  const std::string dir = shared + "/fixtures/csf";
  std::ifstream in(dir + "/fixture.json");
  if (!in) {
    std::fprintf(stderr, "bench_csf: cannot read %s/fixture.json\n", dir.c_str());
    return 1;
  }
  const nlohmann::json fx = nlohmann::json::parse(in);

  // The reference times are process CPU seconds on a loaded machine: compare with our CPU time as well as wall time.
  std::printf("%-10s %-15s %8s %9s %9s %8s %7s %7s %8s  %s\n", "case", "setting", "points", "wall s", "cpu s",
              "ref cpu", "x wall", "x cpu", "agree", "ISPRS ours (reference): type I / type II / total % / kappa");
  struct Job {
    Cloud::Ptr cloud;
    pcl_hfl::ClothSimulationOptions params;
    std::vector<std::uint8_t> reference;
    double reference_cpu;
  };
  std::vector<Job> jobs;
  for (const auto& [name, c] : fx.at("cases").items()) {
    if (!only_case.empty() && name != only_case) continue;
    Cloud::Ptr cloud(new Cloud);
    if (pcl::io::loadPCDFile(shared + "/" + c.at("input").get<std::string>(), *cloud) < 0) return 1;
    std::vector<std::uint8_t> gt;
    if (c.contains("ground_truth")) gt = loadLabels(dir + "/" + c.at("ground_truth").at("labels").get<std::string>());
    for (const auto& [setting, run] : c.at("runs").items()) {
      if (!only_setting.empty() && setting != only_setting) continue;
      const auto& s = fx.at("settings").at(setting);
      pcl_hfl::ClothSimulationFilter<pcl::PointXYZ> csf;
      pcl_hfl::ClothSimulationOptions p;
      p.slope_smoothing = s.at("bSloopSmooth").get<bool>();
      p.cloth_resolution = s.at("cloth_resolution").get<double>();
      p.rigidness = s.at("rigidness").get<int>();
      p.class_threshold = s.at("class_threshold").get<double>();
      p.time_step = s.at("time_step").get<double>();
      p.iterations = s.at("interations").get<int>();
      csf.setOptions(p);
      csf.setNumberOfThreads(threads);
      csf.setInputCloud(cloud);
      std::vector<double> wall, cpu;
      pcl::Indices off_ground;
      for (int r = 0; r < runs; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        const std::clock_t c0 = std::clock();
        csf.filter(off_ground);
        cpu.push_back(static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
        wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      std::sort(wall.begin(), wall.end());
      std::sort(cpu.begin(), cpu.end());
      const double median = wall[wall.size() / 2], median_cpu = cpu[cpu.size() / 2];
      std::vector<std::uint8_t> labels(cloud->size(), 1);
      for (const auto i : off_ground) labels[i] = 0;
      const std::vector<std::uint8_t> ref = loadLabels(dir + "/" + run.at("labels").get<std::string>());
      std::size_t same = 0;
      for (std::size_t k = 0; k < ref.size() && k < labels.size(); ++k) same += ref[k] == labels[k];
      const double ref_cpu = run.at("cpu_seconds").get<double>();
      jobs.push_back({cloud, p, ref, ref_cpu});
      std::printf("%-10s %-15s %8zu %9.4f %9.4f %8.3f %6.1fx %6.1fx %8.6f", name.c_str(), setting.c_str(),
                  cloud->size(), median, median_cpu, ref_cpu, ref_cpu / median, ref_cpu / median_cpu,
                  ref.empty() ? 0.0 : double(same) / ref.size());
      if (!gt.empty()) {
        const Isprs o = isprs(labels, gt);
        const auto& r = run.at("isprs");
        std::printf("  %.2f / %.2f / %.2f / %.3f  (%.2f / %.2f / %.2f / %.3f)", o.type1, o.type2, o.total, o.kappa,
                    r.at("type_I_pct").get<double>(), r.at("type_II_pct").get<double>(),
                    r.at("total_error_pct").get<double>(), r.at("kappa").get<double>());
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  }
  if (batch_threads > 0 && !jobs.empty()) {
    // Largest clouds first, so the last ones to finish are short.
    std::sort(jobs.begin(), jobs.end(), [](const Job& a, const Job& b) { return a.reference_cpu > b.reference_cpu; });
    std::vector<int> agree(jobs.size(), 0);
    double reference_sum = 0.0;
    for (const auto& j : jobs) reference_sum += j.reference_cpu;
    const auto t0 = std::chrono::steady_clock::now();
#pragma omp parallel for schedule(dynamic, 1) num_threads(batch_threads)
    for (long k = 0; k < static_cast<long>(jobs.size()); ++k) {
      const Job& j = jobs[static_cast<std::size_t>(k)];
      pcl_hfl::ClothSimulationFilter<pcl::PointXYZ> csf;
      csf.setOptions(j.params);
      csf.setNumberOfThreads(1);
      csf.setInputCloud(j.cloud);
      pcl::Indices off_ground;
      csf.filter(off_ground);
      std::vector<std::uint8_t> labels(j.cloud->size(), 1);
      for (const auto i : off_ground) labels[i] = 0;
      agree[static_cast<std::size_t>(k)] = labels == j.reference;
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("batch: %zu clouds on %d threads (one cloth per thread): wall %.3f s; reference single-threaded sum "
                "%.3f s: %.1fx; %d of %zu label sets equal to the reference\n",
                jobs.size(), batch_threads, wall, reference_sum, reference_sum / wall,
                static_cast<int>(std::count(agree.begin(), agree.end(), 1)), jobs.size());
  }
  return 0;
}
