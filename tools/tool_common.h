#pragma once
// Shared plumbing of the pcl_hfl_* tools: exit codes, one-line errors, timing. No algorithms live here.
#include <chrono>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/features/model_loading.h>

namespace pcl_hfl_tools {

enum ExitCode : int {
  kExitOk = 0,       ///< everything done
  kExitFailed = 1,   ///< an input or operation failed
  kExitUsage = 2,    ///< bad command line
  kExitPartial = 3,  ///< batch run: some inputs failed, the others were written
};

/** Runs `body`, turning pcl_hfl exceptions into "tool: error: message" on stderr + exit 1 and
 *  boost::program_options errors into a usage hint + exit 2. */
int runTool(const char* tool_name, const std::function<int()>& body);

/** Seconds since construction, for --time output. */
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

/** Parses argv against \p opts (whose caption carries the usage text); the remaining positional arguments go to the
 *  option named \p positional when given. Prints the options and returns false on -h/--help; throws
 *  boost::program_options errors (exit 2 through runTool) otherwise. */
bool parseCommandLine(int argc, char** argv, const boost::program_options::options_description& opts,
                      boost::program_options::variables_map& vm, const char* positional = nullptr);

/** The model-selection options every model-using tool shares; call finishModelOptions after parsing. */
struct ModelOptions {
  pcl_hfl::ModelSource source;
  bool normalize = false, no_normalize = false;
  int octree_depth = 0;
  double crop_radius = std::numeric_limits<double>::quiet_NaN();  ///< NaN: the config's
  std::string coordinates;
  int threads = 0;
};
boost::program_options::options_description modelOptionsDescription(ModelOptions& options);
/** Applies the overrides and the thread count. \throws boost::program_options::error on contradictions. */
pcl_hfl::ModelSource finishModelOptions(ModelOptions& options);

/** Input paths from arguments, a list file, or '-' (stdin), one per line; blank lines and '#' comments skipped. */
std::vector<std::string> collectInputs(const std::vector<std::string>& args, const std::string& list_file);

/** Log a line to stderr (stdout carries data in pipelines). */
void logInfo(const std::string& line);

}  // namespace pcl_hfl_tools
