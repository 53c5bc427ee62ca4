// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The model keywords of Model, PlaceRecognizer and describe_files (pcl_hfl_describe's model options) as a
// pcl_hfl::ModelSource.
#include <cstdint>
#include <optional>
#include <string>

#include <pcl_hfl/model/model_loading.h>

#include "bindings.h"

/** The keywords, in the order of modelSourceFromArgs's parameters after `preset`'s. */
#define MODEL_SOURCE_PY_ARGS                                                                                    \
  py::kw_only(), py::arg("preset") = "default", py::arg("config") = py::none(), py::arg("weights") = py::none(), \
      py::arg("random_weights") = false, py::arg("seed") = 0, py::arg("octree_depth") = py::none(),              \
      py::arg("normalize") = py::none(), py::arg("coordinates") = py::none(), py::arg("crop_radius") = py::none(), \
      py::arg("precision") = "fp32", py::arg("threads") = py::none()

namespace pcl_hfl_python {

/** \throws pcl_hfl::InvalidInputError for values the tools refuse as bad usage (negative threads, a config and a
 *  preset other than the default, ...). Applies `threads` (set_num_threads) when given. */
pcl_hfl::ModelSource modelSourceFromArgs(const std::string& preset, const py::object& config,
                                         const py::object& weights, bool random_weights, std::uint64_t seed,
                                         std::optional<int> octree_depth, std::optional<bool> normalize,
                                         std::optional<std::string> coordinates, std::optional<double> crop_radius,
                                         const std::string& precision, std::optional<int> threads);

/** The keywords of a dict (Model.options). \throws pcl_hfl::InvalidInputError for an unknown key. */
pcl_hfl::ModelSource modelSourceFromDict(const py::dict& keywords);

/** The keywords that rebuild \p source (threads left out: process-wide, not part of the model). */
py::dict modelSourceDict(const pcl_hfl::ModelSource& source);

}  // namespace pcl_hfl_python
