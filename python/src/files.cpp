// SPDX-License-Identifier: BSD-3-Clause
// Model identities, descriptor sets and their .desc files, PCD clouds.
#include <optional>

#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>

#include "bindings.h"

namespace pcl_hfl_python {

namespace {

using pcl_hfl::io::DescriptorSet;
using pcl_hfl::io::ModelIdentity;

DescriptorSet makeDescriptorSet(std::vector<std::string> names, const py::handle& data, const ModelIdentity& model) {
  auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(data);
  if (!a || a.ndim() != 2)
    throw pcl_hfl::InvalidInputError("descriptors must be a 2-D array (one row per name)");
  if (static_cast<std::size_t>(a.shape(0)) != names.size())
    throw pcl_hfl::InvalidInputError("there are " + std::to_string(names.size()) + " names but " +
                                     std::to_string(a.shape(0)) + " descriptor rows");
  DescriptorSet set;
  set.descriptor_size = static_cast<int>(a.shape(1));
  set.model = model;
  set.names = std::move(names);
  set.data.assign(a.data(), a.data() + a.size());
  set.validate();
  return set;
}

std::vector<std::string> pathsArg(const py::handle& paths) {
  std::vector<std::string> out;
  if (py::isinstance<py::str>(paths) || py::hasattr(paths, "__fspath__")) {
    out.push_back(pathArg(paths));
  } else {
    for (const auto& p : paths) out.push_back(pathArg(p));
  }
  return out;
}

}  // namespace

void bindFiles(py::module_& m) {
  py::class_<ModelIdentity>(m, "ModelIdentity",
                            "What made a descriptor: the network's configuration and weights digests, the "
                            "preprocessing and the arithmetic. Descriptors of different identities never mix.")
      .def(py::init<>())
      .def_readwrite("preset", &ModelIdentity::preset)
      .def_readwrite("config_hash", &ModelIdentity::config_hash)
      .def_readwrite("weights_hash", &ModelIdentity::weights_hash)
      .def_readwrite("preprocessing", &ModelIdentity::preprocessing)
      .def_readwrite("precision", &ModelIdentity::precision)
      .def("__eq__", [](const ModelIdentity& a, const ModelIdentity& b) { return a == b; }, py::is_operator())
      .def("__ne__", [](const ModelIdentity& a, const ModelIdentity& b) { return a != b; }, py::is_operator())
      .def("__str__", &ModelIdentity::toString)
      .def("__repr__", [](const ModelIdentity& id) { return "<pcl_hfl.ModelIdentity " + id.toString() + ">"; });

  py::class_<DescriptorSet>(m, "DescriptorSet",
                            "Named global descriptors of one model: what a .desc file holds. Immutable; `data` is a "
                            "read-only (len, descriptor_size) float32 view.")
      .def(py::init(&makeDescriptorSet), py::arg("names"), py::arg("data"), py::arg("model"),
           "names: one per row of data ((n, d) floats); model: the ModelIdentity that made them "
           "(Model.identity). Raises InvalidInputError for repeated or empty names, NaN values or a size mismatch.")
      .def_property_readonly("names", [](const DescriptorSet& s) { return s.names; })
      .def_property_readonly("data",
                             [](py::object self) {
                               const auto& s = self.cast<const DescriptorSet&>();
                               py::array_t<float> view({static_cast<py::ssize_t>(s.size()),
                                                        static_cast<py::ssize_t>(s.descriptor_size)},
                                                       s.data.data(), self);
                               py::detail::array_proxy(view.ptr())->flags &=
                                   ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
                               return view;
                             })
      .def_property_readonly("model", [](const DescriptorSet& s) { return s.model; })
      .def_readonly("descriptor_size", &DescriptorSet::descriptor_size)
      .def("__len__", &DescriptorSet::size)
      .def("__repr__", [](const DescriptorSet& s) {
        return "<pcl_hfl.DescriptorSet " + std::to_string(s.size()) + " x " + std::to_string(s.descriptor_size) +
               ", " + s.model.toString() + ">";
      });

  m.def(
      "read_descriptors",
      [](const py::handle& paths, std::optional<ModelIdentity> assume_model) {
        pcl_hfl::io::DescriptorReadOptions options;
        options.assume_model = std::move(assume_model);
        const std::vector<std::string> files = pathsArg(paths);
        py::gil_scoped_release unlocked;
        return files.size() == 1 ? pcl_hfl::io::readDescriptorFile(files[0], options)
                                 : pcl_hfl::io::readDescriptorFiles(files, options);
      },
      py::arg("paths"), py::arg("assume_model") = py::none(),
      "Reads a .desc file (or a pcl_hfl descriptor PCD), or several into one set (one model). assume_model: accept "
      "descriptor PCDs without pcl_hfl metadata as made by this identity. Raises IOError, FormatError, "
      "InvalidInputError (files of different models).");
  m.def(
      "write_descriptors",
      [](const py::handle& path, const DescriptorSet& set, const std::string& format) {
        const std::string file = pathArg(path);
        const auto kind = pcl_hfl::io::parseDescriptorFileFormat(format);
        py::gil_scoped_release unlocked;
        pcl_hfl::io::writeDescriptorFile(file, set, kind);
      },
      py::arg("path"), py::arg("descriptors"), py::arg("format") = "desc",
      "Writes a descriptor set atomically, as pcl_hfl_describe does: format 'desc' (binary .desc), 'pcd' or 'text'.");

  m.def(
      "read_pcd",
      [](const py::handle& path, double recentre_threshold, bool return_origin) -> py::object {
        pcl_hfl::io::PcdReadOptions options;
        options.recentre_threshold = recentre_threshold;
        const std::string file = pathArg(path);
        pcl_hfl::io::LoadedCloud cloud;
        {
          py::gil_scoped_release unlocked;
          cloud = pcl_hfl::io::loadPointsPCD(file, options);
        }
        py::array_t<float> points = toArray(cloud.points);
        if (!return_origin) return std::move(points);
        return py::make_tuple(points, py::make_tuple(cloud.origin.x(), cloud.origin.y(), cloud.origin.z()));
      },
      py::arg("path"), py::arg("recentre_threshold") = 1.0e5, py::arg("return_origin") = false,
      "The finite x, y, z of a PCD file (any layout PCL reads) as an (N, 3) float32 array, exactly what "
      "pcl_hfl_describe reads. Clouds with a |coordinate| above recentre_threshold (UTM) are re-centred in double "
      "first; return_origin=True also returns the subtracted (x, y, z). Raises IOError, FormatError.");
  m.def(
      "write_pcd",
      [](const py::handle& path, const py::handle& points, std::optional<std::vector<float>> intensity,
         std::optional<std::vector<float>> time, std::optional<std::vector<std::uint8_t>> label,
         std::optional<std::vector<double>> viewpoint) {
        const std::string file = pathArg(path);
        const PointsArg arg(points);
        const pcl_hfl::PointMatrix matrix = arg.matrix();
        pcl_hfl::io::PcdPointFields fields;
        if (intensity) fields.intensity = &*intensity;
        if (time) fields.time = &*time;
        if (label) fields.label = &*label;
        const std::vector<double> vp = viewpoint.value_or(std::vector<double>{0, 0, 0, 1, 0, 0, 0});
        if (vp.size() != 7)
          throw pcl_hfl::InvalidInputError("viewpoint must be 7 numbers (tx ty tz qw qx qy qz)");
        py::gil_scoped_release unlocked;
        pcl_hfl::io::writePointsPCD(file, matrix, fields, vp);
      },
      py::arg("path"), py::arg("points"), py::arg("intensity") = py::none(), py::arg("time") = py::none(),
      py::arg("label") = py::none(), py::arg("viewpoint") = py::none(),
      "Writes (N, 3) points as a binary PCD atomically (x y z float32, then the optional per-point fields "
      "intensity, t and label), as the library writes submaps. Raises InvalidInputError, IOError.");
}

}  // namespace pcl_hfl_python
