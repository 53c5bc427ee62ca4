#pragma once
// A one-line progress bar on stderr with rate and ETA; silent when stderr is not a terminal or when disabled.
#include <cstddef>
#include <string>

#include "tool_common.h"

namespace pcl_hfl_tools {

class ProgressBar {
 public:
  ProgressBar(std::size_t total, bool enabled);
  void update(std::size_t done);
  void finish();
  /** A log line on stderr that does not tangle with the bar. */
  void message(const std::string& line);

 private:
  std::size_t total_;
  bool enabled_;
  Stopwatch clock_;
  double last_draw_ = -1.0;
};

}  // namespace pcl_hfl_tools
