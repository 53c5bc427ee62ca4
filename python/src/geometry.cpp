// SPDX-License-Identifier: BSD-3-Clause
// Ground classification (the Cloth Simulation Filter core) and voxel downsampling of numpy clouds.
#include <cstdint>

#include <pcl_hfl/filters/cloth_simulation.h>
#include <pcl_hfl/filters/voxel_downsample_core.h>

#include "bindings.h"

namespace pcl_hfl_python {

void bindGeometry(py::module_& m) {
  using Options = pcl_hfl::ClothSimulationOptions;
  py::class_<Options>(m, "ClothSimulationOptions",
                      "Cloth Simulation Filter settings; the defaults are the reference CSF's, hotformerloc() the "
                      "paper's ground removal (resolution 1.0, rigidness 2, threshold 0.5).")
      .def(py::init([](const py::kwargs& kwargs) { return optionsFromKwargs<Options>(kwargs, "ClothSimulationOptions"); }))
      .def_static("hotformerloc", &Options::hotFormerLoc)
      .def_readwrite("cloth_resolution", &Options::cloth_resolution, "grid spacing of the cloth (m), > 0")
      .def_readwrite("rigidness", &Options::rigidness, "0..14 (> 14 acts as fully rigid)")
      .def_readwrite("time_step", &Options::time_step)
      .def_readwrite("class_threshold", &Options::class_threshold, "ground if |z - cloth| < this (m)")
      .def_readwrite("iterations", &Options::iterations)
      .def_readwrite("slope_smoothing", &Options::slope_smoothing)
      .def("__repr__", [](const Options& o) {
        return "<pcl_hfl.ClothSimulationOptions cloth_resolution=" + std::to_string(o.cloth_resolution) +
               " rigidness=" + std::to_string(o.rigidness) + " time_step=" + std::to_string(o.time_step) +
               " class_threshold=" + std::to_string(o.class_threshold) + " iterations=" +
               std::to_string(o.iterations) + " slope_smoothing=" + (o.slope_smoothing ? "True" : "False") + ">";
      });

  m.def(
      "ground_mask",
      [](const py::handle& points, const std::optional<Options>& options, unsigned int threads) {
        if (!py::isinstance<py::array>(points))
          throw pcl_hfl::InvalidInputError("points must be a numpy array of shape (N, 3)");
        // The filter computes in double: float64 (N, 3) C-contiguous arrays are read in place.
        auto xyz = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(points);
        if (!xyz || xyz.ndim() != 2 || xyz.shape(1) != 3)
          throw pcl_hfl::InvalidInputError("points must have shape (N, 3), not " +
                                           std::string(py::str(points.attr("shape"))));
        const Options o = options.value_or(Options());
        o.validate();
        const auto n = static_cast<std::size_t>(xyz.shape(0));
        py::array_t<bool> mask(static_cast<py::ssize_t>(n));
        static_assert(sizeof(bool) == sizeof(std::uint8_t), "labels are written as bytes");
        auto* labels = reinterpret_cast<std::uint8_t*>(mask.mutable_data());
        const double* data = xyz.data();
        {
          py::gil_scoped_release unlocked;
          pcl_hfl::ClothSimulation csf(o);
          csf.setNumberOfThreads(threads);
          csf.classify(data, n, labels);
        }
        return mask;
      },
      py::arg("points"), py::arg("options") = py::none(), py::arg("threads") = 0,
      "The Cloth Simulation Filter's ground classification (label for label the reference CSF's): an (N,) bool "
      "array, True for ground, of an (N, 3) array of x, y, z (z up). options: ClothSimulationOptions (default: "
      "the reference's; ClothSimulationOptions.hotformerloc() for the paper's). threads: of the per-point "
      "classification (0: OpenMP's default). Raises InvalidInputError (empty, non-finite, bad options).");

  m.def(
      "voxel_downsample",
      [](const py::handle& points, double leaf_size, bool return_voxels) -> py::object {
        const PointsArg arg(points);
        const pcl_hfl::PointMatrix matrix = arg.matrix();
        pcl_hfl::PointMatrix out;
        std::vector<std::int64_t> voxel_of;
        {
          py::gil_scoped_release unlocked;
          out = pcl_hfl::voxelDownsample(matrix, leaf_size, return_voxels ? &voxel_of : nullptr);
        }
        py::array_t<float> centroids = toArray(out);
        if (!return_voxels) return std::move(centroids);
        const auto rows = static_cast<py::ssize_t>(voxel_of.size());
        return py::make_tuple(centroids, toArray(std::move(voxel_of), {rows}));
      },
      py::arg("points"), py::arg("leaf_size"), py::arg("return_voxels") = false,
      "Open3D's voxel_down_sample: the mean of the points of every occupied voxel of side leaf_size (grid from the "
      "minimum minus half a voxel), as (M, 3) float32 rows in the order of their voxels' first points; rows with a "
      "non-finite coordinate are skipped. return_voxels=True also returns, for each input row, its output row "
      "(-1 when skipped). Raises InvalidInputError for a leaf size that is not positive and finite.");
}

}  // namespace pcl_hfl_python
