// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_bench: latency of the descriptor pipeline (preprocessing, octree, network) on one cloud.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <sys/resource.h>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/model/model_cost.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/threading.h>

#include "model_tool_options.h"

namespace po = boost::program_options;
using namespace pcl_hfl_tools;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double peakRssMiB() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;  // Linux reports KiB
}

int run(int argc, char** argv) {
  std::string cloud_path, save_weights;
  int runs = 5, warmup = 1, batch = 1, synthetic = 0;
  ModelOptions model_opts;
  po::options_description opts(
      "Usage: pcl_hfl_bench --cloud scan.pcd | --synthetic N [options]\n"
      "Times preprocessing + octree + network for one cloud (repeated --batch times in one batch).\n"
      "Without --weights the network has seeded random weights (the cost does not depend on the values).\n"
      "Example: pcl_hfl_bench --cloud karawatha.voxel0.8.pcd --preset cs-wild-places --threads 2\n"
      "         pcl_hfl_bench --preset cs-wild-places --save-weights full.pth   (a full-size weights file)\n"
      "Options");
  opts.add_options()("help,h", "print this help")(
      "cloud", po::value(&cloud_path), "input PCD (x y z)")(
      "synthetic", po::value(&synthetic), "instead of --cloud: N seeded random points in [-1,1]^3")(
      "runs", po::value(&runs)->default_value(runs), "timed runs")(
      "warmup", po::value(&warmup)->default_value(warmup), "untimed runs first")(
      "batch", po::value(&batch)->default_value(batch), "clouds per batch (copies of the input)")(
      "save-weights", po::value(&save_weights),
      "write the model's weights (the official .pth layout) to FILE and exit: with seeded random weights, a "
      "full-size file for timing the loading");
  opts.add(modelOptionsDescription(model_opts));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm)) return kExitOk;
  if (model_opts.weights_path.empty()) model_opts.random_weights = true;
  if (!save_weights.empty()) {
    pcl_hfl::loadModel(toModelSource(model_opts)).model->saveWeights(save_weights);
    std::printf("wrote %s\n", save_weights.c_str());
    return kExitOk;
  }
  if (cloud_path.empty() == (synthetic <= 0)) throw po::error("give exactly one of --cloud FILE and --synthetic N");
  if (runs < 1 || warmup < 0 || batch < 1) throw po::error("--runs and --batch must be >= 1, --warmup >= 0");

  const pcl_hfl::LoadedModel loaded = pcl_hfl::loadModel(toModelSource(model_opts));
  const int used_threads = pcl_hfl::getNumThreads();
  const pcl_hfl::ModelConfig& cfg = loaded.model->getConfig();
  const pcl_hfl::HotFormerLoc& model = *loaded.model;
  const double model_rss = peakRssMiB();
  const pcl_hfl::PointMatrix raw =
      synthetic > 0 ? pcl_hfl::PointMatrix(pcl_hfl::PointMatrix::Random(synthetic, 3)) : pcl_hfl::io::loadPointsPCD(cloud_path).points;
  if (synthetic > 0) cloud_path = "synthetic";

  const pcl_hfl::PreprocessingOptions& popts = loaded.preprocessing;
  std::vector<double> t_prep, t_octree, t_net, t_total;
  std::size_t leaves = 0;
  pcl_hfl::ModelCost cost;
  for (int r = 0; r < warmup + runs; ++r) {
    Stopwatch total;
    const std::vector<pcl_hfl::PointMatrix> clouds(static_cast<std::size_t>(batch),
                                                   pcl_hfl::preparePoints(raw, popts));
    const double prep = total.seconds();
    pcl_hfl::Octree octree(cfg.octree_depth);
    octree.build(clouds);
    const double oct = total.seconds();
    const auto desc = model.computeDescriptors(octree);
    const double all = total.seconds();
    leaves = octree.getLevel(cfg.octree_depth).size();
    if (r == 0) cost = pcl_hfl::estimateModelCost(cfg, octree);
    if (r < warmup) continue;
    t_prep.push_back(prep);
    t_octree.push_back(oct - prep);
    t_net.push_back(all - oct);
    t_total.push_back(all);
  }
  const char* wait_policy = std::getenv("OMP_WAIT_POLICY");
  std::printf("cloud %s: %zu points, %zu leaves at depth %d, batch %d, %d threads (OpenMP wait %s; %s), %s, %d "
              "runs\n",
              cloud_path.c_str(), static_cast<std::size_t>(raw.rows()), leaves, cfg.octree_depth, batch,
              used_threads, wait_policy ? wait_policy : "default", pcl_hfl::blasDescription().c_str(),
              pcl_hfl::toString(model.getPrecision()).c_str(), runs);
  std::printf("median seconds: total %.4f  preprocessing %.4f  octree %.4f  network %.4f\n", median(t_total),
              median(t_prep), median(t_octree), median(t_net));
  std::printf("min total %.4f  max total %.4f  peak RSS %.1f MiB (%.1f MiB once the model was ready)\n",
              *std::min_element(t_total.begin(), t_total.end()), *std::max_element(t_total.begin(), t_total.end()),
              peakRssMiB(), model_rss);
  const double gemm = pcl_hfl::measureGemmGflops();
  std::printf("official work %.1f GFLOP (linear %.1f, conv %.1f, attention %.1f): achieved %.1f GFLOP/s; "
              "machine float32 GEMM %.1f GFLOP/s\n",
              cost.total(), cost.linear_gflop, cost.conv_gflop, cost.attention_gflop, cost.total() / median(t_net),
              gemm);
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_bench", [&] { return run(argc, argv); });
}
