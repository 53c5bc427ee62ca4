#pragma once
/** \file data_files.h Where shipped data (model presets, the default model) is found: one search order for the
 *  library, the tools and the installed package. No LibTorch, so tools that only list presets stay light. */
#include <string>
#include <vector>

namespace pcl_hfl {

/** The folders searched for models, in order: $PCL_HFL_MODELS_DIR (if set), the source tree's models/ (a build
 *  tree), the installed data directory's models/. */
std::vector<std::string> modelDirectories();

/** The first `<dir>/<file>` that exists, or an empty string. */
std::string findModelFile(const std::string& file);

/** Names of all presets (`<name>.cfg` in the model folders), sorted, without duplicates. */
std::vector<std::string> presetNames();

}  // namespace pcl_hfl
