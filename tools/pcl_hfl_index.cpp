// pcl_hfl_index: build, grow and inspect a descriptor index (.hfli) from .desc files.
#include <iostream>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/positions.h>

#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_index", [&]() -> int {
    po::options_description opts(
        "Usage: pcl_hfl_index [options] -o MAP.hfli DESC...\n"
        "Builds an index from .desc files (binary or pcl_hfl PCD), or grows an existing one with --base.\n"
        "Example: pcl_hfl_index -o map.hfli --positions poses.csv --mode int8 run1.desc run2.desc\n"
        "         pcl_hfl_index --base map.hfli -o map.hfli run3.desc   (append)\n"
        "         pcl_hfl_index --info map.hfli\n"
        "Options");
    retrieval::IndexParams defaults;
    opts.add_options()
        ("help,h", "print this help")
        ("output,o", po::value<std::string>(), "index file to write (atomic; may equal --base)")
        ("base", po::value<std::string>(), "existing index to append the inputs to")
        ("positions", po::value<std::string>(), "CSV name,x,y[,z] attached to matching names")
        ("mode", po::value<std::string>(), "exact | kdtree | kmeans | int8 (default exact, or the base's); kdtree/kmeans structures "
         "are built here and stored in the index")
        ("trees", po::value<int>(), ("kdtree: randomised trees (default " + std::to_string(defaults.kdtree_trees) + ")").c_str())
        ("branching", po::value<int>(), ("kmeans: branching factor (default " + std::to_string(defaults.kmeans_branching) + ")").c_str())
        ("iterations", po::value<int>(), ("kmeans: iterations per level (default " + std::to_string(defaults.kmeans_iterations) + ")").c_str())
        ("checks", po::value<int>(), ("kdtree/kmeans: leaves checked per query (default " + std::to_string(defaults.checks) + ")").c_str())
        ("rerank", po::value<int>(), ("int8: shortlist re-ranked exactly (default " + std::to_string(defaults.rerank) + ")").c_str())
        ("info", po::value<std::string>(), "print a summary of an index and exit")
        ("inputs", po::value<std::vector<std::string>>()->multitoken(), ".desc files");
    po::variables_map vm;
    if (!pcl_hfl_tools::parseCommandLine(argc, argv, opts, vm, "inputs")) return pcl_hfl_tools::kExitOk;
    if (vm.count("info")) {
      const auto index = retrieval::DescriptorIndex::load(vm["info"].as<std::string>());
      std::size_t with_pos = 0;
      for (std::size_t i = 0; i < index.size(); ++i) with_pos += index.getPosition(i).has_value();
      const auto& p = index.getParams();
      std::cout << "descriptors\t" << index.size() << "\ndimension\t" << index.getDimension() << "\nmodel\t"
                << index.getModel().toString() << "\nmode\t" << retrieval::toString(p.mode) << "\npositions\t"
                << with_pos << "\ntrees\t" << p.kdtree_trees << "\nbranching\t" << p.kmeans_branching
                << "\niterations\t" << p.kmeans_iterations << "\nchecks\t" << p.checks << "\nrerank\t" << p.rerank
                << "\n";
      return pcl_hfl_tools::kExitOk;
    }
    if (!vm.count("output")) throw po::error("--output is required");
    const std::vector<std::string> inputs =
        vm.count("inputs") ? vm["inputs"].as<std::vector<std::string>>() : std::vector<std::string>();
    if (inputs.empty() && !vm.count("base")) throw po::error("no input .desc files");

    retrieval::DescriptorIndex index = vm.count("base") ? retrieval::DescriptorIndex::load(vm["base"].as<std::string>())
                                                        : retrieval::DescriptorIndex();
    retrieval::IndexParams params = index.getParams();
    try {  // bad mode names or values are usage errors
      if (vm.count("mode")) params.mode = retrieval::parseSearchMode(vm["mode"].as<std::string>());
      if (vm.count("trees")) params.kdtree_trees = vm["trees"].as<int>();
      if (vm.count("branching")) params.kmeans_branching = vm["branching"].as<int>();
      if (vm.count("iterations")) params.kmeans_iterations = vm["iterations"].as<int>();
      if (vm.count("checks")) params.checks = vm["checks"].as<int>();
      if (vm.count("rerank")) params.rerank = vm["rerank"].as<int>();
      index.setParams(params);
    } catch (const InvalidInputError& e) {
      throw po::error(e.what());
    }
    for (const auto& path : inputs) {
      const io::DescriptorSet set = io::readDescriptorFile(path);
      try {
        index.add(set);
      } catch (const InvalidInputError& e) {
        throw InvalidInputError(path + ": " + e.what());
      }
      pcl_hfl_tools::logInfo("pcl_hfl_index: " + path + ": " + std::to_string(set.size()) + " descriptors");
    }
    if (vm.count("positions")) {
      const std::string csv = vm["positions"].as<std::string>();
      const auto records = retrieval::readPositionsCsv(csv);
      const std::size_t matched = index.attachPositions(records);
      pcl_hfl_tools::logInfo("pcl_hfl_index: " + csv + ": " + std::to_string(matched) + " of " +
                             std::to_string(records.size()) + " positions matched a descriptor name");
    }
    index.save(vm["output"].as<std::string>());
    pcl_hfl_tools::logInfo("pcl_hfl_index: wrote " + vm["output"].as<std::string>() + " (" +
                           std::to_string(index.size()) + " descriptors, mode " + retrieval::toString(params.mode) + ")");
    return pcl_hfl_tools::kExitOk;
  });
}
