// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The model options of tool_common.h as the inference library's ModelSource (for the tools that run the network).
#include <pcl_hfl/model/model_loading.h>

#include "tool_common.h"

namespace pcl_hfl_tools {

/** Validates \p options, applies the thread count and the heap settings (pcl_hfl/memory.h) and returns the source
 *  to load.
 *  \throws boost::program_options::error on bad values or contradictions. */
pcl_hfl::ModelSource toModelSource(const ModelOptions& options);

}  // namespace pcl_hfl_tools
