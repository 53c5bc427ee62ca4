// SPDX-License-Identifier: BSD-3-Clause
#include "progress.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include <unistd.h>

namespace pcl_hfl_tools {

ProgressBar::ProgressBar(std::size_t total, bool enabled, std::string label)
    : total_(total), enabled_(enabled), terminal_(::isatty(2) != 0), label_(std::move(label)) {
  const char* env = std::getenv("PCL_HFL_PROGRESS_SECONDS");
  interval_ = env ? std::atof(env) : 10.0;
  if (!(interval_ > 0.0)) interval_ = 10.0;
}

std::string ProgressBar::status(std::size_t done, double t) const {
  const double rate = t > 0 ? done / t : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : 0.0;
  char buf[128];
  std::snprintf(buf, sizeof(buf), "%zu/%zu %.2f/s ETA %dm%02ds", done, total_, rate, static_cast<int>(eta) / 60,
                static_cast<int>(eta) % 60);
  return buf;
}

void ProgressBar::update(std::size_t done) {
  if (!enabled_) return;
  const double t = clock_.seconds();
  if (!terminal_) {
    if (done < total_ && t - std::max(last_draw_, 0.0) >= interval_) {
      last_draw_ = t;
      std::fprintf(stderr, "%s%sprogress %s\n", label_.c_str(), label_.empty() ? "" : ": ", status(done, t).c_str());
    }
    return;
  }
  if (done < total_ && t - last_draw_ < 0.2) return;
  last_draw_ = t;
  const int width = 30;
  const int filled = total_ ? static_cast<int>(width * done / total_) : width;
  std::fprintf(stderr, "\r[%.*s%*s] %s ", filled, "==============================", width - filled, "",
               status(done, t).c_str());
  std::fflush(stderr);
}

void ProgressBar::message(const std::string& line) {
  std::fprintf(stderr, "%s%s\n", enabled_ && terminal_ ? "\r\033[K" : "", line.c_str());
  if (terminal_) last_draw_ = -1.0;
}

void ProgressBar::finish() {
  if (enabled_ && terminal_) std::fprintf(stderr, "\n");
}

}  // namespace pcl_hfl_tools
