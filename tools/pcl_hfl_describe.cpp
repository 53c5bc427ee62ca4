// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_describe: lidar submaps (.pcd) -> HOTFormerLoc global descriptors (.desc / text / PCD).
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <unistd.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/describe_job.h>
#include <pcl_hfl/io/descriptor_file.h>

#include "model_tool_options.h"
#include "progress.h"

namespace po = boost::program_options;
using namespace pcl_hfl_tools;

namespace {

const char* kUsage =
    "Usage: pcl_hfl_describe [options] IN.pcd... OUT\n"
    "       pcl_hfl_describe [options] --list FILE|- OUT\n"
    "Turns each lidar submap into a HOTFormerLoc global descriptor.\n"
    "  OUT an existing directory, or several inputs -> <name>.desc per input in the directory OUT\n"
    "  one input, OUT not a directory                -> OUT is the descriptor file\n"
    "  --combine / --format text                     -> OUT is one file holding every descriptor (a database)\n"
    "  OUT is -                                      -> every descriptor to stdout (text unless --format)\n"
    "Exit status: 0 all done, 1 failure, 2 bad usage, 3 some inputs failed (the others were written).\n"
    "Example:\n"
    "  pcl_hfl_describe --preset cs-wild-places --weights hotformerloc_cs-wild-places.pth submap.pcd submap.desc\n"
    "  find map/ -name '*.pcd' | pcl_hfl_describe --weights w.pth --combine --list - map.desc\n"
    "Options";

int run(int argc, char** argv) {
  ModelOptions model_opts;
  std::string list_file, format_name = "desc", dump_windows;
  int batch_size = 1;
  std::optional<std::uint64_t> yaw_seed;
  bool combine = false, resume = false, quiet = false, timing = false;
  std::vector<std::string> positional;
  po::options_description opts(kUsage);
  opts.add_options()("help,h", "this help")
      ("list", po::value(&list_file), "read input paths from FILE, one per line ('-' = stdin)")
      ("combine", po::bool_switch(&combine), "write all descriptors into the single file OUT")
      ("format", po::value(&format_name)->default_value("desc"), "desc | text | pcd")
      ("batch-size", po::value(&batch_size)->default_value(1),
       "clouds per octree batch; >1 reproduces the official evaluation chunking (descriptors then depend on batch "
       "mates)")
      ("resume", po::bool_switch(&resume), "skip inputs whose valid output already exists")
      ("quiet,q", po::bool_switch(&quiet), "no progress bar")
      ("time", po::bool_switch(&timing), "print timing on stderr")
      ("yaw-seed", optionalValue(&yaw_seed),
       "turn each input about z by a yaw drawn uniformly from [-180, 180) deg (input i gets the i-th draw of seed "
       "N; not with --resume): tests how a model copes with rotated queries")
      ("dump-windows", po::value(&dump_windows),
       "also write, into the existing directory DIR, each input's attention windows at every attention depth: "
       "<name>.windows_d<depth>.pcd (x y z rgb) and a bird's-eye <name>.windows.png")
      ("inputs", po::value(&positional)->multitoken(), "IN.pcd... OUT (the positional arguments)");
  opts.add(modelOptionsDescription(model_opts));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "inputs")) return kExitOk;
  if (positional.empty()) throw po::error("missing OUT");
  const std::string out_path = positional.back();
  positional.pop_back();
  const std::vector<std::string> inputs = collectInputs(positional, list_file);
  refuseRepeatedInputs(inputs);
  pcl_hfl::DescribeJobOptions job_options;
  job_options.format = pcl_hfl::io::parseDescriptorFileFormat(format_name);
  job_options.combine = combine;
  job_options.resume = resume;
  job_options.batch_size = batch_size;
  job_options.yaw_seed = yaw_seed;
  job_options.dump_windows = dump_windows;
  if (out_path == "-") {
    // One stream: every descriptor goes into it, as text unless another format is asked for (not onto a terminal).
    job_options.in_memory = true;
    if (vm["format"].defaulted()) job_options.format = pcl_hfl::io::DescriptorFileFormat::kText;
    if (job_options.format != pcl_hfl::io::DescriptorFileFormat::kText && ::isatty(STDOUT_FILENO))
      throw po::error("refusing to write binary descriptors to a terminal (use --format text, or redirect stdout)");
  }
  std::optional<pcl_hfl::DescribeJob> job;
  try {  // where the outputs go follows from the arguments: a layout that cannot be is bad usage
    job.emplace(toModelSource(model_opts), inputs, out_path, job_options);
  } catch (const pcl_hfl::InvalidInputError& e) {
    throw po::error(e.what());
  }
  std::vector<std::string> read = inputs;
  read.push_back(list_file);
  if (!job_options.in_memory) refuseOutputOverInput(job->getTargets(), read);

  std::unique_ptr<ProgressBar> progress;
  pcl_hfl::DescribeJobHooks hooks;
  hooks.progress = [&](std::size_t finished, std::size_t total) {
    if (!progress) progress = std::make_unique<ProgressBar>(total, !quiet, "pcl_hfl_describe");
    progress->update(finished);
  };
  hooks.message = [&](const std::string& line) {
    const std::string text = "pcl_hfl_describe: " + line;
    if (progress) progress->message(text);
    else logInfo(text);
  };
  const pcl_hfl::DescribeJobSummary summary = job->run(hooks);
  if (progress) progress->finish();
  if (job_options.in_memory) {
    const std::string bytes = pcl_hfl::io::encodeDescriptorFile(job->getCombined(), job->getOptions().format);
    std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    std::cout.flush();
    if (!std::cout) throw pcl_hfl::IOError("cannot write to stdout");
  }

  std::cerr << "pcl_hfl_describe: " << summary.done << " done, " << summary.skipped << " skipped, " << summary.failed
            << " failed";
  if (timing && summary.done)
    std::cerr << ", model ready in " << summary.model_seconds << " s, " << summary.seconds << " s total, "
              << (summary.seconds - summary.model_seconds) / summary.done << " s/cloud";
  std::cerr << "\n";
  if (summary.failed == 0) return kExitOk;
  return summary.done + summary.skipped > 0 ? kExitPartial : kExitFailed;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool("pcl_hfl_describe", [&] { return run(argc, argv); });
}
