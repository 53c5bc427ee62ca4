#include "progress.h"

#include <cstdio>
#include <unistd.h>

namespace pcl_hfl_tools {

ProgressBar::ProgressBar(std::size_t total, bool enabled) : total_(total), enabled_(enabled && ::isatty(2)) {}

void ProgressBar::update(std::size_t done) {
  if (!enabled_) return;
  const double t = clock_.seconds();
  if (done < total_ && t - last_draw_ < 0.2) return;
  last_draw_ = t;
  const int width = 30;
  const int filled = total_ ? static_cast<int>(width * done / total_) : width;
  const double rate = t > 0 ? done / t : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : 0.0;
  std::fprintf(stderr, "\r[%.*s%*s] %zu/%zu %.2f/s ETA %dm%02ds ", filled, "==============================",
               width - filled, "", done, total_, rate, static_cast<int>(eta) / 60, static_cast<int>(eta) % 60);
  std::fflush(stderr);
}

void ProgressBar::message(const std::string& line) {
  std::fprintf(stderr, "%s%s\n", enabled_ ? "\r\033[K" : "", line.c_str());
  last_draw_ = -1.0;
}

void ProgressBar::finish() {
  if (enabled_) std::fprintf(stderr, "\n");
}

}  // namespace pcl_hfl_tools
