// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_simulate: generate a world from a seed, scan it with ground and aerial lidars, write it in real layouts.
#include <cstdio>
#include <memory>
#include <string>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/scanner_model.h>
#include <pcl_hfl/simulation/world_simulation.h>
#include <pcl_hfl/threading.h>

#include "progress.h"
#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;
using namespace pcl_hfl::simulation;

namespace {
const char* kTool = "pcl_hfl_simulate";

/** The presets with the command line's overrides. \throws po::error for unusable values (exit 2). */
SimulationOptions configure(const po::variables_map& vm) {
  try {
    SimulationOptions c = SimulationOptions::preset(vm["scale"].as<std::string>(),
                                                  parseWorldKind(vm["kind"].as<std::string>()),
                                                  vm["seed"].as<std::uint64_t>());
    bool custom = false;
    auto set = [&](const char* name, auto& field) {
      using T = std::decay_t<decltype(field)>;
      if (vm.count(name)) field = vm[name].as<T>(), custom = true;
    };
    if (vm.count("size")) c.world.size_x = c.world.size_y = vm["size"].as<double>(), custom = true;
    set("runs", c.traversal.runs);
    set("route-length", c.traversal.max_route_length);
    set("frame-stride", c.traversal.frame_stride);
    set("aerial-scanner", c.aerial.scanner);
    set("aerial-altitude", c.aerial.altitude);
    set("aerial-spacing", c.aerial.line_spacing);
    set("aerial-stride", c.aerial.frame_stride);
    set("tile-size", c.aerial.tile_size);
    if (vm.count("scanners")) {
      const std::string list = vm["scanners"].as<std::string>();
      for (std::size_t start = 0; start <= list.size();) {
        const std::size_t comma = std::min(list.find(',', start), list.size());
        const std::string item = list.substr(start, comma - start);
        const std::size_t colon = item.find(':');
        if (colon == std::string::npos) throw InvalidInputError("--scanners: '" + item + "' is not scanner:platform");
        ScannerModel::preset(item.substr(0, colon));  // validates the name
        c.traversal.sensors.emplace_back(item.substr(0, colon), parsePlatform(item.substr(colon + 1)));
        start = comma + 1;
      }
      custom = true;
    }
    if (custom) c.scale += "+custom";
    c.aerial.enabled = !vm.count("no-aerial");
    c.scan_frame = vm.count("deskew") ? PointFrame::kDeskewed : PointFrame::kRaw;
    c.point_times = vm.count("point-times") > 0;
    c.scan_labels = !vm.count("no-scan-labels");
    c.realism = !vm.count("no-realism");
    c.pictures = vm.count("pictures") > 0;
    c.traversal_mode = parseTraversalMode(vm["traversal"].as<std::string>());
    if (vm["threads"].as<int>() < 0) throw InvalidInputError("--threads must not be negative");
    WorldSimulation check(c);  // the remaining checks, before anything is written
    return c;
  } catch (const InvalidInputError& e) {
    throw po::error(e.what());
  }
}
int run(int argc, char** argv) {
  po::options_description opts(
      "Usage: pcl_hfl_simulate -o DIR [options]\n"
      "Generates a forest or town from a seed, scans it along ground runs that revisit the same places (on other\n"
      "days, with changes) and from a drone survey, and writes DIR/ in real-data layouts: world.json,\n"
      "runs/<run>/{scans/NNNNNN.pcd, poses.txt, times.txt, run.json}, aerial/tile_<i>_<j>.pcd + tiles.csv, truth/,\n"
      "world.png and realism.json (see docs/simulator.md). Same options, same bytes, at any thread count.\n"
      "Example: pcl_hfl_simulate -o /tmp/forest1 --scale tiny --kind forest --seed 1\n"
      "         pcl_hfl_simulate -o /data/sim/town2 --scale standard --kind urban --seed 2 --threads 2\n"
      "Options");
  opts.add_options()
      ("help,h", "print this help")
      ("output,o", po::value<std::string>(), "world directory to write (must not exist unless --overwrite)")
      ("scale", po::value<std::string>()->default_value("tiny"), "preset: tiny (250 m) | standard (800 m)")
      ("kind", po::value<std::string>()->default_value("forest"), "forest | urban")
      ("seed", po::value<std::uint64_t>()->default_value(1), "world seed")
      ("size", po::value<double>(), "world side, metres (square; overrides the preset)")
      ("runs", po::value<int>(), "ground runs (tiny 2, standard 3)")
      ("route-length", po::value<double>(), "metres per ground run")
      ("frame-stride", po::value<int>(), "simulate and write every k-th sensor frame of the ground runs "
                                         "(forest/urban: 10/5)")
      ("scanners", po::value<std::string>(), "comma-separated scanner:platform per run, cycled; scanners "
                                            "vlp16 | vlp16_spinning | vlp32c | os1_64 | livox_avia, platforms handheld | "
                                            "backpack | vehicle; e.g. vlp16_spinning:handheld,vlp32c:backpack")
      ("aerial-scanner", po::value<std::string>(), "aerial_vlp32c (default) | pushbroom")
      ("aerial-altitude", po::value<double>(), "metres above the canopy (default 60)")
      ("aerial-spacing", po::value<double>(), "metres between flight lines (default 70)")
      ("aerial-stride", po::value<int>(), "simulate every k-th aerial frame (tiny 16, standard 8)")
      ("tile-size", po::value<double>(), "aerial tile side, metres (tiny 125, standard 200)")
      ("no-aerial", "skip the aerial survey")
      ("deskew", "write ground scans motion-compensated (default: raw, each point in its firing's sensor frame)")
      ("point-times", "add a per-point time offset field t to ground scans")
      ("no-scan-labels", "skip the per-point ground-truth labels of ground scans")
      ("no-realism", "skip the realism figures")
      ("pictures", "also write pictures/ (a scan, a ground/aerial submap pair, an aerial tile)")
      ("traversal", po::value<std::string>()->default_value("single"), "Embree calls: single | packet8 | packet16 | stream")
      ("threads", po::value<int>()->default_value(0), "threads (0: $OMP_NUM_THREADS or all cores); the output "
                                                       "does not depend on it")
      ("overwrite", "replace DIR if it exists")
      ("quiet,q", "no progress lines");
  po::variables_map vm;
  if (!pcl_hfl_tools::parseCommandLine(argc, argv, opts, vm)) return pcl_hfl_tools::kExitOk;
  if (!vm.count("output")) throw po::error("--output is required");
  SimulationOptions config = configure(vm);
  config.threads = setNumThreads(vm["threads"].as<int>());

  const bool quiet = vm.count("quiet") > 0;
  WorldSimulation sim(config);
  std::unique_ptr<pcl_hfl_tools::ProgressBar> bar;  // one per stage (run, aerial survey)
  std::string stage;
  sim.setProgressCallback([&](const std::string& s, std::size_t done, std::size_t total) {
    if (s != stage) {
      if (bar) bar->finish();
      bar = std::make_unique<pcl_hfl_tools::ProgressBar>(total, !quiet, std::string(kTool) + " " + s);
      stage = s;
    }
    bar->update(done);
  });
  sim.setLogCallback([&](const std::string& line) {
    if (quiet) return;
    if (bar) bar->finish(), bar.reset(), stage.clear();
    pcl_hfl_tools::logInfo(std::string(kTool) + ": " + line);
  });
  const std::string out = vm["output"].as<std::string>();
  const SimulationSummary s = sim.run(out, vm.count("overwrite") > 0);
  if (bar) bar->finish();
  char line[512];
  std::snprintf(line, sizeof(line),
                "%s: done in %.1f s: world %.2f s, prototype BVHs %.2f s, %zu scene builds %.2f s (largest: %zu "
                "terrain and building triangles, %zu instanced), %.2f M rays/s on %d threads, realism %.1f s",
                kTool, s.total_seconds, s.world_seconds, s.prototype_bvh_seconds, s.scene_builds,
                s.scene_build_seconds, s.unique_triangles_max, s.instanced_triangles_max, s.raysPerSecond() / 1e6,
                config.threads, s.realism_seconds);
  pcl_hfl_tools::logInfo(line);
  if (!s.realism_text.empty()) pcl_hfl_tools::logInfo("realism:\n" + s.realism_text);
  pcl_hfl_tools::logInfo(std::string(kTool) + ": wrote " + out);
  return pcl_hfl_tools::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool(kTool, [&] { return run(argc, argv); });
}
