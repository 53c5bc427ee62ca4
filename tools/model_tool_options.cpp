#include "model_tool_options.h"

#include <pcl_hfl/memory.h>
#include <pcl_hfl/threading.h>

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
  s.precision = pcl_hfl::parsePrecision(o.precision);
  pcl_hfl::setNumThreads(o.threads);
  pcl_hfl::reserveHugePageHeap();
  return s;
}

}  // namespace pcl_hfl_tools
