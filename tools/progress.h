// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Progress of a long run on stderr: a one-line bar with rate and ETA on a terminal; otherwise (logs, pipelines,
// batch scripts) a plain line every PCL_HFL_PROGRESS_SECONDS (default 10 s), as rsync/pv do.
#include <cstddef>
#include <string>

#include "tool_common.h"

namespace pcl_hfl_tools {

class ProgressBar {
 public:
  /** \p label starts the plain lines (the tool's name). Nothing at all when not \p enabled. */
  ProgressBar(std::size_t total, bool enabled, std::string label = std::string());
  void update(std::size_t done);
  void finish();
  /** A log line on stderr that does not tangle with the bar. */
  void message(const std::string& line);

 private:
  std::string status(std::size_t done, double seconds) const;

  std::size_t total_;
  bool enabled_;
  bool terminal_;
  std::string label_;
  double interval_;
  Stopwatch clock_;
  double last_draw_ = -1.0;
};

}  // namespace pcl_hfl_tools
