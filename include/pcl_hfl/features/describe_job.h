// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file describe_job.h Many .pcd clouds -> descriptor files, as pcl_hfl_describe does it: where each output goes,
 *  what a resumed run skips, batches, failures counted per input, a combined database rewritten now and then so a
 *  killed run leaves a valid, resumable file. The tool parses arguments around it; other front ends (the Python
 *  package, a cluster fan-out) drive the same job and write the same files. */
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/model/model_loading.h>

namespace pcl_hfl {

struct DescribeJobOptions {
  io::DescriptorFileFormat format = io::DescriptorFileFormat::kBinary;
  /** Every descriptor into the one file `output` (a database). Text output is always combined. */
  bool combine = false;
  /** Nothing written: the descriptors stay in combined() (pcl_hfl_describe's OUT '-'). Implies combine. */
  bool in_memory = false;
  /** Skip inputs whose output already holds a valid descriptor of the same model. */
  bool resume = false;
  /** Clouds per octree batch; > 1 reproduces the official evaluation chunking (descriptors then depend on batch
   *  mates). */
  int batch_size = 1;
  /** Turn input i about z by the i-th yaw of this seed (pcl_hfl::seededYaws). Not with resume. */
  std::optional<std::uint64_t> yaw_seed;
  /** Existing directory for each input's attention windows (<name>.windows_d<depth>.pcd, <name>.windows.png). */
  std::string dump_windows;
  /** A combined database is rewritten (atomically) at most this often while the job runs. */
  double flush_seconds = 30.0;
};

/** What a job did: every input is done, skipped (resumed) or failed. */
struct DescribeJobSummary {
  std::size_t done = 0, skipped = 0, failed = 0;
  double model_seconds = 0;  ///< loading the model (0 when nothing was left to describe)
  double seconds = 0;        ///< the whole run
};

/** Optional observers of a running job; each may be empty. */
struct DescribeJobHooks {
  std::function<void(std::size_t finished, std::size_t total)> progress;  ///< after each batch
  /** A per-input error ("error: <file>: why") or warning line, without the tool's name. */
  std::function<void(const std::string& line)> message;
};

class DescribeJob {
 public:
  /** Plans where each input goes: one file per input (in the directory `output`, or `output` itself for a single
   *  input that is not a directory) or the one combined file `output`. Loads no model.
   *  \throws InvalidInputError for no inputs, a combined output that is a directory, several uncombined inputs
   *  without an existing output directory, two inputs writing one output, a yaw seed with resume, a missing
   *  dump_windows directory, a batch size < 1. */
  DescribeJob(ModelSource source, std::vector<std::string> inputs, std::string output, DescribeJobOptions options);

  const std::vector<std::string>& getInputs() const { return inputs_; }
  /** The output file of each input (the combined file for all of them when combined). */
  const std::vector<std::string>& getTargets() const { return targets_; }
  const DescribeJobOptions& getOptions() const { return options_; }
  bool isCombined() const { return options_.combine; }

  /** Removes temporaries that killed runs left beside the outputs, applies resume, loads the model if anything is
   *  left and describes it. An input that cannot be read or described is counted as failed and reported through
   *  hooks.message; the others are written. \throws InvalidInputError when resume meets a combined file of another
   *  model; IOError/ModelError/FormatError for the outputs and the model. */
  DescribeJobSummary run(const DescribeJobHooks& hooks = {});

  /** The combined descriptors (previous ones of a resumed file included) after run(); empty when not combined. */
  const io::DescriptorSet& getCombined() const { return combined_; }

 private:
  ModelSource source_;
  std::vector<std::string> inputs_;
  std::string output_;
  DescribeJobOptions options_;
  std::vector<std::string> targets_;
  io::DescriptorSet combined_;
};

}  // namespace pcl_hfl
