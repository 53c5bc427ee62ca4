// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_describe: lidar submaps (.pcd) -> HOTFormerLoc global descriptors (.desc / text / PCD).
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/attention_windows.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/model/model_loading.h>
#include <pcl_hfl/filters/rotation.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>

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

std::string stemOf(const std::string& path) {
  std::string base = path.substr(path.find_last_of('/') + 1);
  const auto dot = base.rfind(".pcd");
  if (dot != std::string::npos && dot + 4 == base.size()) base.resize(dot);
  return base;
}

bool isDirectory(const std::string& p) {
  std::error_code ec;
  return std::filesystem::is_directory(p, ec);
}

bool fileExists(const std::string& p) {
  std::error_code ec;
  return std::filesystem::exists(p, ec);
}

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
  if (inputs.empty()) throw po::error("no input clouds");
  refuseRepeatedInputs(inputs);
  if (batch_size < 1) throw po::error("--batch-size must be >= 1");
  // A turned input is the same model's descriptor of another view, so it may meet as-recorded ones in an evaluation;
  // but its seed is not recorded, and a resumed run would keep outputs of another seed (or none) silently.
  if (yaw_seed && resume) throw po::error("--yaw-seed cannot be resumed (the seed is not recorded in the outputs)");
  if (!dump_windows.empty() && !isDirectory(dump_windows))
    throw po::error("--dump-windows '" + dump_windows + "' is not an existing directory");
  auto format = pcl_hfl::io::parseDescriptorFileFormat(format_name);
  const bool to_stdout = out_path == "-";
  if (to_stdout) {
    // One stream: every descriptor goes into it, as text unless another format is asked for (not onto a terminal).
    combine = true;
    if (vm["format"].defaulted()) format = pcl_hfl::io::DescriptorFileFormat::kText;
    if (format != pcl_hfl::io::DescriptorFileFormat::kText && ::isatty(STDOUT_FILENO))
      throw po::error("refusing to write binary descriptors to a terminal (use --format text, or redirect stdout)");
  }
  if (format == pcl_hfl::io::DescriptorFileFormat::kText) combine = true;
  // OUT is a directory (one file per input) when it is one, or when several inputs are not combined.
  const bool out_is_directory = !combine && (inputs.size() > 1 || isDirectory(out_path));
  if (combine && isDirectory(out_path)) throw po::error("OUT '" + out_path + "' is a directory; --combine needs a file");
  if (out_is_directory && !isDirectory(out_path))
    throw po::error("several inputs need OUT to be an existing directory (or use --combine)");
  const pcl_hfl::ModelSource source = toModelSource(model_opts);
  const int descriptor_size = pcl_hfl::resolveModelConfig(source).output_dim;

  Stopwatch clock;
  // The identity first (cheap): what is already done is known before the network is built.
  const pcl_hfl::io::ModelIdentity identity = pcl_hfl::modelIdentity(source);

  // Where each input goes; refuse silent overwrites of one output by two inputs.
  std::vector<std::string> targets(inputs.size(), out_path);
  if (out_is_directory) {
    const std::string ext = format == pcl_hfl::io::DescriptorFileFormat::kPcd ? ".desc.pcd" : ".desc";
    std::map<std::string, std::string> seen;
    for (std::size_t i = 0; i < inputs.size(); ++i) {
      targets[i] = (std::filesystem::path(out_path) / (stemOf(inputs[i]) + ext)).string();
      if (!seen.emplace(targets[i], inputs[i]).second)
        throw pcl_hfl::InvalidInputError("'" + inputs[i] + "' and '" + seen[targets[i]] + "' would both write '" +
                                         targets[i] + "'");
    }
  }
  std::vector<std::string> read = inputs;
  read.push_back(list_file);
  refuseOutputOverInput(targets, read);
  // What killed runs left behind: temporaries of these outputs whose writer is gone.
  std::map<std::string, std::set<std::string>> outputs_by_dir;
  for (const auto& t : targets) {
    const std::filesystem::path p(t);
    outputs_by_dir[p.parent_path().string()].insert(p.filename().string());
  }
  for (const auto& [dir, names] : outputs_by_dir) pcl_hfl::io::removeStaleTemporaries(dir, names);

  pcl_hfl::io::DescriptorSet combined;
  combined.descriptor_size = descriptor_size;
  combined.model = identity;
  std::set<std::string> already;
  std::size_t skipped = 0, done = 0, failed = 0;
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    // One output per input (a file, or a file in the OUT directory): a valid one from the same model is kept.
    if (resume && !combine && fileExists(targets[i])) {
      try {
        if (pcl_hfl::io::readDescriptorFile(targets[i]).model == identity) {
          ++skipped;
          continue;
        }
      } catch (const pcl_hfl::Exception&) {  // unreadable -> redo it
      }
    }
    todo.push_back(i);
  }
  if (resume && combine && !to_stdout && fileExists(out_path) && format != pcl_hfl::io::DescriptorFileFormat::kText) {
    pcl_hfl::io::DescriptorSet previous = pcl_hfl::io::readDescriptorFile(out_path);
    std::string reason;
    if (!pcl_hfl::io::isCompatible(combined, previous, &reason))  // never mix models in one database
      throw pcl_hfl::InvalidInputError("--resume: '" + out_path + "' holds descriptors of another model (" + reason +
                                       "); describe into a new file, or drop --resume to replace it");
    combined.append(previous);
    already.insert(previous.names.begin(), previous.names.end());
    std::vector<std::size_t> rest;
    for (std::size_t i : todo) {
      if (already.count(inputs[i])) ++skipped;
      else rest.push_back(i);
    }
    todo = rest;
  }

  std::optional<pcl_hfl::LoadedModel> loaded;
  std::optional<pcl_hfl::DescriptorPipeline> pipeline_storage;
  if (!todo.empty()) {
    loaded = pcl_hfl::loadModel(source);
    pipeline_storage.emplace(loaded->model);
    pipeline_storage->setPreprocessing(loaded->preprocessing);
    if (timing) logInfo("pcl_hfl_describe: model ready in " + std::to_string(clock.seconds()) + " s");
  }

  // Drawn in input order: input i gets the i-th draw, whatever else fails.
  const std::vector<double> yaws =
      yaw_seed ? pcl_hfl::seededYaws(inputs.size(), *yaw_seed) : std::vector<double>();
  ProgressBar progress(todo.size(), !quiet, "pcl_hfl_describe");
  const std::size_t dim = static_cast<std::size_t>(combined.descriptor_size);
  double last_flush = clock.seconds();
  for (std::size_t first = 0; first < todo.size(); first += static_cast<std::size_t>(batch_size)) {
    std::vector<pcl_hfl::PointMatrix> prepared;
    std::vector<std::size_t> members;
    const std::size_t last = std::min(todo.size(), first + static_cast<std::size_t>(batch_size));
    for (std::size_t j = first; j < last; ++j) {
      const std::string& in = inputs[todo[j]];
      try {
        auto cloud = pcl_hfl::io::loadPointsPCD(in);
        if (yaw_seed) pcl_hfl::rotateAboutZ(cloud.points, yaws[todo[j]]);
        pcl_hfl::PreprocessingStats stats;
        prepared.push_back(pipeline_storage->prepare(cloud.points, &stats));
        members.push_back(todo[j]);
        if (!dump_windows.empty())
          pcl_hfl::writeAttentionWindows((std::filesystem::path(dump_windows) / stemOf(in)).string(),
                                         pcl_hfl::attentionWindows(*pipeline_storage, cloud.points));
        if (stats.keptFraction() < pcl_hfl::kLowKeptFraction)
          progress.message("pcl_hfl_describe: warning: " + in + ": only " +
                           std::to_string(prepared.back().rows()) + " of " +
                           std::to_string(stats.num_input - stats.num_cropped) +
                           " points lie in the model's unit box after preprocessing (normalise=" +
                           (pipeline_storage->getPreprocessing().normalize ? "on" : "off") +
                           "): are the points in the frame the model expects? (--normalize / --no-normalize)");
      } catch (const pcl_hfl::InvalidInputError& e) {  // preprocessing: name the file
        ++failed;
        progress.message("pcl_hfl_describe: error: " + in + ": " + e.what());
      } catch (const pcl_hfl::Exception& e) {  // reader errors already name the file
        ++failed;
        progress.message(std::string("pcl_hfl_describe: error: ") + e.what());
      }
    }
    std::vector<float> d;
    try {  // a descriptor that is not finite (or zero where the model normalizes) fails its clouds
      if (!prepared.empty()) d = pipeline_storage->describeBatch(prepared);
    } catch (const pcl_hfl::InvalidInputError& e) {
      for (std::size_t m : members) progress.message("pcl_hfl_describe: error: " + inputs[m] + ": " + e.what());
      failed += members.size();
      members.clear();
    }
    if (!members.empty()) {
      for (std::size_t m = 0; m < members.size(); ++m) {
        const float* row = d.data() + m * dim;
        if (!combine) {
          pcl_hfl::io::DescriptorSet one;
          one.descriptor_size = combined.descriptor_size;
          one.model = identity;
          one.append(inputs[members[m]], row);
          pcl_hfl::io::writeDescriptorFile(targets[members[m]], one, format);
        } else {
          combined.append(inputs[members[m]], row);
        }
        ++done;
      }
    }
    progress.update(last);
    // A combined database is rewritten atomically now and then, so a killed run leaves a valid, resumable file.
    if (combine && !to_stdout && format != pcl_hfl::io::DescriptorFileFormat::kText &&
        clock.seconds() - last_flush > 30.0) {
      pcl_hfl::io::writeDescriptorFile(out_path, combined, format);
      last_flush = clock.seconds();
    }
  }
  progress.finish();
  if (to_stdout) {
    const std::string bytes = pcl_hfl::io::encodeDescriptorFile(combined, format);
    std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    std::cout.flush();
    if (!std::cout) throw pcl_hfl::IOError("cannot write to stdout");
  } else if (combine && !combined.empty()) {
    pcl_hfl::io::writeDescriptorFile(out_path, combined, format);
  }

  std::cerr << "pcl_hfl_describe: " << done << " done, " << skipped << " skipped, " << failed << " failed";
  if (timing && done) std::cerr << ", " << clock.seconds() << " s total, " << clock.seconds() / done << " s/cloud";
  std::cerr << "\n";
  if (failed == 0) return kExitOk;
  return done + skipped > 0 ? kExitPartial : kExitFailed;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool("pcl_hfl_describe", [&] { return run(argc, argv); });
}
