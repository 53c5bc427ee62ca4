// SPDX-License-Identifier: BSD-3-Clause
#include "model_tool_options.h"

#include <pcl_hfl/memory.h>
#include <pcl_hfl/threading.h>

// jemalloc's options, read from this symbol when the tool links it (pcl_hfl_describe, pcl_hfl_bench:
// tools/CMakeLists.txt): transparent huge pages (a first touch costs ~1 ms per MB in 4 KiB pages here) except for
// its own metadata, one arena for all threads, freed memory kept for the next cloud instead of handed back and
// faulted in again, and large blocks in that same arena. Unused where the tool runs on glibc's malloc
// (pcl_hfl_train, sanitizer builds).
extern "C" {
extern const char* malloc_conf;
const char* malloc_conf =
    "thp:always,metadata_thp:disabled,narenas:1,dirty_decay_ms:-1,muzzy_decay_ms:-1,oversize_threshold:0";
}

namespace pcl_hfl_tools {

pcl_hfl::ModelSource toModelSource(const ModelOptions& o) {
  validateModelOptions(o);
  pcl_hfl::ModelSource s;
  s.preset = o.preset;
  s.config_path = o.config_path;
  s.weights_path = o.weights_path;
  s.random_weights = o.random_weights;
  s.seed = o.seed;
  if (o.normalize || o.no_normalize) s.normalize_points = o.normalize;
  s.octree_depth = o.octree_depth;
  if (!o.coordinates.empty()) s.coordinates = o.coordinates;
  s.crop_radius = o.crop_radius;
  if (!o.normalize_centre.empty()) s.normalize_centre = o.normalize_centre;
  s.precision = pcl_hfl::parsePrecision(o.precision);
  pcl_hfl::setNumThreads(o.threads);
  pcl_hfl::reserveHugePageHeap();
  return s;
}

}  // namespace pcl_hfl_tools
