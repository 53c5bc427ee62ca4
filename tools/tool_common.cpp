#include "tool_common.h"

#include <cmath>
#include <fstream>
#include <iostream>

#include <pcl_hfl/threading.h>

#include <boost/program_options/errors.hpp>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl_tools {

int runTool(const char* tool_name, const std::function<int()>& body) {
  try {
    return body();
  } catch (const boost::program_options::error& e) {
    std::cerr << tool_name << ": " << e.what() << " (see " << tool_name << " --help)\n";
    return kExitUsage;
  } catch (const pcl_hfl::InvalidInputError& e) {
    std::cerr << tool_name << ": error: " << e.what() << "\n";
    return kExitFailed;
  } catch (const std::exception& e) {
    std::cerr << tool_name << ": error: " << e.what() << "\n";
    return kExitFailed;
  }
}

namespace po = boost::program_options;

bool parseCommandLine(int argc, char** argv, const po::options_description& opts, po::variables_map& vm,
                      const char* positional) {
  po::positional_options_description pos;
  if (positional) pos.add(positional, -1);
  po::store(po::command_line_parser(argc, argv).options(opts).positional(pos).run(), vm);
  if (vm.count("help")) {
    std::cout << opts << "\n";
    return false;
  }
  po::notify(vm);
  return true;
}

po::options_description modelOptionsDescription(ModelOptions& o) {
  po::options_description d("Model");
  d.add_options()
    ("preset", po::value(&o.source.preset)->default_value(o.source.preset),
     ("shipped model preset: " + [] {
        std::string names;
        for (const auto& n : pcl_hfl::ModelConfig::presetNames()) names += (names.empty() ? "" : ", ") + n;
        return names;
      }()).c_str())
    ("model-config", po::value(&o.source.config_path), "official [MODEL] config file instead of a preset")
    ("weights", po::value(&o.source.weights_path), "official weights: .pth state dict or .ckpt checkpoint")
    ("random-weights", po::bool_switch(&o.source.random_weights),
     "seeded random weights (pipeline testing only: the descriptors mean nothing)")
    ("seed", po::value(&o.source.seed)->default_value(0), "seed for --random-weights")
    ("octree-depth", po::value(&o.octree_depth), "override the config's octree depth")
    ("normalize", po::bool_switch(&o.normalize), "force bbox normalisation of the input points")
    ("no-normalize", po::bool_switch(&o.no_normalize), "points are already in [-1,1]")
    ("coordinates", po::value(&o.coordinates), "override: cartesian | cylindrical")
    ("crop-radius", po::value(&o.crop_radius),
     "keep points within R m (horizontally) of the sensor first (0: all; default: the config's crop_radius). "
     "Raw 360-degree scans need one for training; describe with the value the model was trained with")
    ("threads", po::value(&o.threads)->default_value(0), "threads (0: $OMP_NUM_THREADS or all cores)");
  return d;
}

pcl_hfl::ModelSource finishModelOptions(ModelOptions& o) {
  if (o.normalize && o.no_normalize) throw po::error("--normalize and --no-normalize exclude each other");
  if (o.normalize || o.no_normalize) o.source.normalize_points = o.normalize;
  if (o.octree_depth != 0) o.source.octree_depth = o.octree_depth;
  if (!o.coordinates.empty()) o.source.coordinates = o.coordinates;
  if (!std::isnan(o.crop_radius)) {
    if (!(o.crop_radius >= 0.0) || !std::isfinite(o.crop_radius)) throw po::error("--crop-radius must be >= 0");
    o.source.crop_radius = o.crop_radius;
  }
  if (!o.source.random_weights && o.source.weights_path.empty())
    throw po::error("--weights FILE is required (or --random-weights for pipeline tests)");
  pcl_hfl::setNumThreads(o.threads);
  return o.source;
}

std::vector<std::string> collectInputs(const std::vector<std::string>& args, const std::string& list_file) {
  std::vector<std::string> inputs;
  const auto readList = [&inputs](std::istream& in) {
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (!line.empty() && line[0] != '#') inputs.push_back(line);
    }
  };
  if (!list_file.empty()) {
    if (list_file == "-") {
      readList(std::cin);
    } else {
      std::ifstream in(list_file);
      if (!in) throw pcl_hfl::IOError("cannot open list file '" + list_file + "'");
      readList(in);
    }
  }
  for (const auto& a : args) {
    if (a == "-") readList(std::cin);
    else inputs.push_back(a);
  }
  return inputs;
}

void logInfo(const std::string& line) { std::cerr << line << "\n"; }

}  // namespace pcl_hfl_tools
