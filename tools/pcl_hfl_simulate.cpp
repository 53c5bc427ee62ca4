// pcl_hfl_simulate: generate a world from a seed, scan it with ground and aerial lidars, write it in real layouts.
#include <cstdio>
#include <iostream>
#include <string>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/world_simulation.h>

namespace po = boost::program_options;
using namespace pcl_hfl;
using namespace pcl_hfl::simulation;

namespace {
enum ExitCode : int { kExitOk = 0, kExitFailed = 1, kExitUsage = 2 };

void logLine(const std::string& line) { std::cerr << "pcl_hfl_simulate: " << line << std::endl; }

/** A percentage per stage on stderr, at most every 10 %. */
class StageProgress {
 public:
  explicit StageProgress(bool enabled) : enabled_(enabled) {}
  void operator()(const std::string& stage, std::size_t done, std::size_t total) {
    if (!enabled_ || total == 0) return;
    const int pct = static_cast<int>(100 * done / total);
    if (stage != stage_) stage_ = stage, last_ = -10;
    if (pct >= last_ + 10 || done == total) {
      last_ = pct;
      std::cerr << "  " << stage << ": " << done << "/" << total << " frames (" << pct << "%)\n";
    }
  }

 private:
  bool enabled_;
  std::string stage_;
  int last_ = -10;
};
}  // namespace

int main(int argc, char** argv) {
  po::options_description opts(
      "Usage: pcl_hfl_simulate -o DIR [options]\n"
      "Generates a forest or town from a seed, scans it along ground runs that revisit the same places (on other\n"
      "days, with changes) and from a drone survey, and writes DIR/ in real-data layouts: world.json,\n"
      "runs/<run>/{scans/NNNNNN.pcd, poses.txt, times.txt, run.json}, aerial/tile_<i>_<j>.pcd + tiles.csv, truth/,\n"
      "world.png and realism.json (see docs/simulator.md). Same options, same bytes.\n"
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
      ("frame-stride", po::value<int>(), "simulate and write every k-th sensor frame of the ground runs (forest/urban: 10/5)")
      ("scanners", po::value<std::string>(), "comma-separated scanner:platform per run, cycled; scanners "
                                              "vlp16 | vlp16_spinning | vlp32c | livox_avia, platforms handheld | "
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
      ("threads", po::value<int>()->default_value(0), "threads (0 = all cores); the output does not depend on it")
      ("overwrite", "replace DIR if it exists")
      ("quiet,q", "no progress lines");
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(argc, argv).options(opts).run(), vm);
    po::notify(vm);
    if (vm.count("help")) {
      std::cout << opts << std::endl;
      return kExitOk;
    }
    if (!vm.count("output")) throw po::error("--output is required");
  } catch (const po::error& e) {
    std::cerr << "pcl_hfl_simulate: " << e.what() << "\n(see pcl_hfl_simulate --help)" << std::endl;
    return kExitUsage;
  }

  SimulationConfig config;
  try {  // bad values are usage errors
    config = SimulationConfig::preset(vm["scale"].as<std::string>(), parseWorldKind(vm["kind"].as<std::string>()),
                                      vm["seed"].as<std::uint64_t>());
    bool custom = false;
    auto set = [&](const char* name, auto& field) {
      using T = std::decay_t<decltype(field)>;
      if (vm.count(name)) field = vm[name].as<T>(), custom = true;
    };
    if (vm.count("size")) config.world.size_x = config.world.size_y = vm["size"].as<double>(), custom = true;
    set("runs", config.traversal.runs);
    set("route-length", config.traversal.max_route_length);
    set("frame-stride", config.traversal.frame_stride);
    set("aerial-scanner", config.aerial.scanner);
    set("aerial-altitude", config.aerial.altitude);
    set("aerial-spacing", config.aerial.line_spacing);
    set("aerial-stride", config.aerial.frame_stride);
    set("tile-size", config.aerial.tile_size);
    if (vm.count("scanners")) {
      std::string list = vm["scanners"].as<std::string>();
      for (std::size_t start = 0; start <= list.size();) {
        const std::size_t comma = std::min(list.find(',', start), list.size());
        const std::string item = list.substr(start, comma - start);
        const std::size_t colon = item.find(':');
        if (colon == std::string::npos) throw InvalidInputError("--scanners: '" + item + "' is not scanner:platform");
        config.traversal.sensors.emplace_back(item.substr(0, colon), parsePlatform(item.substr(colon + 1)));
        start = comma + 1;
      }
      custom = true;
    }
    if (custom) config.scale += "+custom";
    config.aerial.enabled = !vm.count("no-aerial");
    config.scan_frame = vm.count("deskew") ? PointFrame::kDeskewed : PointFrame::kRaw;
    config.point_times = vm.count("point-times") > 0;
    config.scan_labels = !vm.count("no-scan-labels");
    config.realism = !vm.count("no-realism");
    config.pictures = vm.count("pictures") > 0;
    config.threads = vm["threads"].as<int>();
    config.traversal_mode = parseTraversalMode(vm["traversal"].as<std::string>());
    if (config.threads < 0) throw InvalidInputError("--threads must not be negative");
  } catch (const InvalidInputError& e) {
    std::cerr << "pcl_hfl_simulate: " << e.what() << "\n(see pcl_hfl_simulate --help)" << std::endl;
    return kExitUsage;
  }

  try {
    WorldSimulation sim(config);
    const bool quiet = vm.count("quiet") > 0;
    StageProgress progress(!quiet);
    sim.setProgressCallback(std::ref(progress));
    if (!quiet) sim.setLogCallback(logLine);
    const std::string out = vm["output"].as<std::string>();
    const SimulationSummary s = sim.run(out, vm.count("overwrite") > 0);
    char line[512];
    std::snprintf(line, sizeof(line),
                  "done in %.1f s: world %.2f s, prototype BVHs %.2f s, %zu scene builds %.2f s (largest: %zu terrain "
                  "and building triangles, %zu instanced), %.2f M rays/s, realism %.1f s",
                  s.total_seconds, s.world_seconds, s.prototype_bvh_seconds, s.scene_builds, s.scene_build_seconds,
                  s.unique_triangles_max, s.instanced_triangles_max, s.raysPerSecond() / 1e6, s.realism_seconds);
    logLine(line);
    if (!s.realism_text.empty()) std::cerr << "realism:\n" << s.realism_text;
    logLine("wrote " + out);
    return kExitOk;
  } catch (const Exception& e) {
    std::cerr << "pcl_hfl_simulate: error: " << e.what() << std::endl;
    return kExitFailed;
  } catch (const std::exception& e) {
    std::cerr << "pcl_hfl_simulate: error: " << e.what() << std::endl;
    return kExitFailed;
  }
}
