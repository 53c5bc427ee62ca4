// pcl_hfl_query: top-k matches of query descriptors against an index, as TSV (default) or JSON.
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/match_report.h>

#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_query", [&]() -> int {
    po::options_description opts(
        "Usage: pcl_hfl_query [options] -i MAP.hfli QUERY.desc...\n"
        "Prints the k best database matches of every query descriptor.\n"
        "Example: pcl_hfl_query -i map.hfli -k 5 --max-distance 0.8 scans.desc > matches.tsv\n"
        "Options");
    opts.add_options()
        ("help,h", "print this help")
        ("index,i", po::value<std::string>(), "index file (.hfli) from pcl_hfl_index")
        ("k,k", po::value<int>()->default_value(25), "matches per query")
        ("format", po::value<std::string>()->default_value("tsv"), "tsv | json")
        ("max-distance", po::value<float>(), "drop matches with a larger L2 descriptor distance")
        ("mode", po::value<std::string>(), "override the index's search mode: exact | kdtree | kmeans | int8")
        ("checks", po::value<int>(), "override kdtree/kmeans leaves checked per query")
        ("rerank", po::value<int>(), "override the int8 shortlist size")
        ("output,o", po::value<std::string>(), "write here (atomic) instead of stdout")
        ("inputs", po::value<std::vector<std::string>>()->multitoken(), "query .desc files");
    po::positional_options_description pos;
    pos.add("inputs", -1);
    po::variables_map vm;
    po::store(po::command_line_parser(argc, argv).options(opts).positional(pos).run(), vm);
    po::notify(vm);
    if (vm.count("help")) {
      std::cout << opts << "\n";
      return pcl_hfl_tools::kExitOk;
    }
    if (!vm.count("index")) throw po::error("--index is required");
    if (!vm.count("inputs")) throw po::error("no query .desc files");
    const std::string format = vm["format"].as<std::string>();
    if (format != "tsv" && format != "json") throw po::error("--format must be tsv or json, not '" + format + "'");
    const int k = vm["k"].as<int>();
    if (k < 1) throw po::error("-k must be >= 1");
    const auto inputs = vm["inputs"].as<std::vector<std::string>>();
    retrieval::DescriptorIndex index = retrieval::DescriptorIndex::load(vm["index"].as<std::string>());
    retrieval::IndexParams params = index.getParams();
    try {  // bad mode names or values are usage errors
      if (vm.count("mode")) params.mode = retrieval::parseSearchMode(vm["mode"].as<std::string>());
      if (vm.count("checks")) params.checks = vm["checks"].as<int>();
      if (vm.count("rerank")) params.rerank = vm["rerank"].as<int>();
      index.setParams(params);
    } catch (const InvalidInputError& e) {
      throw po::error(e.what());
    }
    const float max_distance =
        vm.count("max-distance") ? vm["max-distance"].as<float>() : std::numeric_limits<float>::infinity();
    std::vector<retrieval::QueryResult> results;
    for (const auto& path : inputs) {
      io::DescriptorSet queries;
      try {
        queries = io::readDescriptorFile(path);
      } catch (const FormatError& e) {
        // Hook: a raw cloud needs the network (pcl_hfl_describe); until this tool takes a model, say so.
        if (path.size() > 4 && path.compare(path.size() - 4, 4, ".pcd") == 0)
          throw InvalidInputError(std::string(e.what()) + "; to query with a point cloud, describe it first with "
                                  "pcl_hfl_describe");
        throw;
      }
      std::vector<retrieval::QueryResult> r;
      try {
        r = retrieval::queryIndex(index, queries, k, max_distance);
      } catch (const InvalidInputError& e) {
        throw InvalidInputError(path + ": " + e.what());
      }
      results.insert(results.end(), r.begin(), r.end());
    }
    auto write = [&](std::ostream& out) {
      if (format == "json") retrieval::writeMatchesJson(out, index, results);
      else retrieval::writeMatchesTsv(out, index, results);
    };
    if (vm.count("output")) {
      io::AtomicFileWriter writer(vm["output"].as<std::string>());
      write(writer.stream());
      writer.commit();
    } else {
      write(std::cout);
      std::cout.flush();
      if (!std::cout) throw IOError("cannot write to stdout");
    }
    pcl_hfl_tools::logInfo("pcl_hfl_query: " + std::to_string(results.size()) + " queries against " +
                           std::to_string(index.size()) + " descriptors (" + retrieval::toString(params.mode) + ")");
    return pcl_hfl_tools::kExitOk;
  });
}
