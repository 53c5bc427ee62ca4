// pcl_hfl_query: top-k matches of query descriptors (or raw .pcd clouds, described with the given model) against an
// index, as TSV (default) or JSON.
#include <iostream>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/features/model_loading.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/match_report.h>

#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;

namespace {

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/** The model for raw-cloud queries, loaded on the first .pcd and checked against the index once. */
class CloudDescriber {
 public:
  CloudDescriber(pcl_hfl_tools::ModelOptions& options, const retrieval::DescriptorIndex& index,
                 const std::string& index_path)
      : options_(options), index_(index), index_path_(index_path) {}

  io::DescriptorSet describe(const std::string& path) {
    if (!loaded_) {
      loaded_ = loadModel(pcl_hfl_tools::finishModelOptions(options_));
      if (loaded_->identity != index_.getModel())
        throw InvalidInputError("model mismatch: index '" + index_path_ + "' holds descriptors of [" +
                                index_.getModel().toString() + "], the given model is [" +
                                loaded_->identity.toString() + "]");
      pipeline_.emplace(loaded_->model);
      pipeline_->setPreprocessing(loaded_->preprocessing);
    }
    const io::LoadedCloud cloud = io::loadPointsPCD(path);  // errors name the file
    PointMatrix prepared;
    try {
      prepared = pipeline_->prepare(cloud.points);
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(path + ": " + e.what());
    }
    io::DescriptorSet set;
    set.dim = pipeline_->getDescriptorSize();
    set.model = loaded_->identity;
    set.append(path, pipeline_->describeBatch({prepared}).data());  // named by its path, as pcl_hfl_describe does
    return set;
  }

 private:
  pcl_hfl_tools::ModelOptions& options_;
  const retrieval::DescriptorIndex& index_;
  std::string index_path_;
  std::optional<LoadedModel> loaded_;
  std::optional<DescriptorPipeline> pipeline_;
};

}  // namespace

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_query", [&]() -> int {
    po::options_description opts(
        "Usage: pcl_hfl_query [options] -i MAP.hfli QUERY.desc|QUERY.pcd...\n"
        "Prints the k best database matches of every query descriptor. Raw .pcd clouds are described first with the\n"
        "model options, which must give the model the index was built with.\n"
        "Exit status: 0 done, 1 failed input or model mismatch, 2 bad usage.\n"
        "Example: pcl_hfl_query -i map.hfli -k 5 --max-distance 0.8 scans.desc > matches.tsv\n"
        "         pcl_hfl_query -i map.hfli --weights w.pth scan.pcd\n"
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
        ("inputs", po::value<std::vector<std::string>>()->multitoken(), "query .desc files or .pcd clouds");
    pcl_hfl_tools::ModelOptions model_opts;
    opts.add(pcl_hfl_tools::modelOptionsDescription(model_opts));
    po::variables_map vm;
    if (!pcl_hfl_tools::parseCommandLine(argc, argv, opts, vm, "inputs")) return pcl_hfl_tools::kExitOk;
    if (!vm.count("index")) throw po::error("--index is required");
    if (!vm.count("inputs")) throw po::error("no query .desc files");
    const std::string format = vm["format"].as<std::string>();
    if (format != "tsv" && format != "json") throw po::error("--format must be tsv or json, not '" + format + "'");
    const int k = vm["k"].as<int>();
    if (k < 1) throw po::error("-k must be >= 1");
    const auto inputs = vm["inputs"].as<std::vector<std::string>>();
    const std::string index_path = vm["index"].as<std::string>();
    retrieval::DescriptorIndex index = retrieval::DescriptorIndex::load(index_path);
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
    CloudDescriber clouds(model_opts, index, index_path);
    std::vector<retrieval::QueryResult> results;
    for (const auto& path : inputs) {
      io::DescriptorSet queries;
      try {
        queries = io::readDescriptorFile(path);
      } catch (const FormatError& e) {
        // Not a descriptor file: a .pcd is a raw cloud to describe (descriptor PCDs carry pcl_hfl metadata).
        if (!endsWith(path, ".pcd")) throw;
        if (!model_opts.source.random_weights && model_opts.source.weights_path.empty())
          throw po::error(std::string(e.what()) + "; to query with a point cloud give the model (--weights FILE, "
                          "or --random-weights for tests)");
        queries = clouds.describe(path);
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
