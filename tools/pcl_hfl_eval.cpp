// pcl_hfl_eval: the official place-recognition protocol (AR@N, AR@1%, MRR) over database and query descriptors.
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/evaluation/place_recognition_evaluation.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/positions.h>

#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_eval", [&]() -> int {
    po::options_description opts(
        "Usage: pcl_hfl_eval --database DB.desc... --queries Q.desc... --metadata META.csv [options]\n"
        "Evaluates retrieval as HOTFormerLoc's eval/pnv_evaluate.py does: exact L2 top-25, true positives within\n"
        "--threshold metres (2-D), one database per run and every (database run, query run) pair, per-location\n"
        "tables and their average. META.csv has a header: name,x,y[,z][,run][,time][,location].\n"
        "Example: pcl_hfl_eval --database db.desc --queries q.desc --metadata meta.csv --threshold 30 \\\n"
        "           --csv results.csv --plot recall.png\n"
        "Options");
    opts.add_options()
        ("help,h", "print this help")
        ("database", po::value<std::vector<std::string>>()->multitoken(), "database .desc files")
        ("queries", po::value<std::vector<std::string>>()->multitoken(), "query .desc files")
        ("metadata", po::value<std::string>(), "positions (and run/time/location) of every name")
        ("threshold", po::value<double>()->default_value(25.0), "true-positive radius in metres (CS-WP 30, WP 3, Oxford 25)")
        ("keep-same-run", "evaluate (run, run) pairs too (official skip_same_run = False, e.g. CS-Campus3D)")
        ("pooled", "one database of all runs per location instead of per-run pairs")
        ("exclude-time", po::value<double>()->default_value(0.0), "drop same-run database entries within this many seconds of the query")
        ("database-runs", po::value<std::string>(), "comma-separated runs used as database (default all)")
        ("csv", po::value<std::string>(), "write the full table (AR@1..25) as CSV")
        ("plot", po::value<std::string>(), "write the recall@N curves as PNG");
    po::variables_map vm;
    if (!pcl_hfl_tools::parseCommandLine(argc, argv, opts, vm)) return pcl_hfl_tools::kExitOk;
    for (const char* required : {"database", "queries", "metadata"})
      if (!vm.count(required)) throw po::error(std::string("--") + required + " is required");
    evaluation::EvaluationOptions opt;
    opt.threshold = vm["threshold"].as<double>();
    if (!(opt.threshold > 0)) throw po::error("--threshold must be positive");
    opt.skip_same_run = !vm.count("keep-same-run");
    opt.pooled = vm.count("pooled") > 0;
    opt.exclude_time_window = vm["exclude-time"].as<double>();
    if (opt.exclude_time_window < 0) throw po::error("--exclude-time must be >= 0");
    if (vm.count("database-runs")) {
      std::istringstream runs(vm["database-runs"].as<std::string>());
      for (std::string r; std::getline(runs, r, ',');) opt.database_runs.push_back(r);
    }
    const auto database = io::readDescriptorFiles(vm["database"].as<std::vector<std::string>>());
    const auto queries = io::readDescriptorFiles(vm["queries"].as<std::vector<std::string>>());
    const auto metadata = retrieval::readPositionsCsv(vm["metadata"].as<std::string>());
    const auto report = evaluation::evaluatePlaceRecognition(database, queries, metadata, opt);
    evaluation::printReport(std::cout, report);
    if (vm.count("csv")) evaluation::writeReportCsv(vm["csv"].as<std::string>(), report);
    if (vm.count("plot")) evaluation::writeRecallPlot(vm["plot"].as<std::string>(), report);
    pcl_hfl_tools::logInfo("pcl_hfl_eval: " + std::to_string(report.pairs.size()) + " pairs over " +
                           std::to_string(report.locations.size()) + " locations");
    return pcl_hfl_tools::kExitOk;
  });
}
