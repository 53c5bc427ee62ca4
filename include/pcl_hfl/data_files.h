// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file data_files.h Where shipped data (model presets, the default model) is found: one search order for the
 *  library, the tools and the installed package. No LibTorch, so tools that only list presets stay light. */
#include <string>
#include <vector>

namespace pcl_hfl {

/** The folders searched for models, in order: $PCL_HFL_MODELS_DIR (if set), `<prefix>/share/pcl_hfl/models` of the
 *  prefix the core library was installed to (found from the library's own path, so an installed tree may be moved;
 *  absent in a build tree), the source tree's models/ (a build tree), the configured installation's data directory. */
std::vector<std::string> modelDirectories();

/** The first `<dir>/<file>` that exists, or an empty string. */
std::string findModelFile(const std::string& file);

/** Names of all presets (`<name>.cfg` in the model folders), sorted, without duplicates. */
std::vector<std::string> presetNames();

}  // namespace pcl_hfl
