// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the binding's files share: numpy arrays in and out, the module's parts, keyword options.
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl_python {

namespace py = pybind11;

/** The x, y, z columns of an (N, k >= 3) array as the library reads them. float32 rows whose columns are adjacent
 *  (C-contiguous (N, k), or a column slice of one) are viewed where they are; any other real dtype or layout is
 *  converted once to float32 (float64 rounds to nearest, as the PCD reader rounds F 8 fields).
 *  \throws pcl_hfl::InvalidInputError for anything else (not an array, 1-D, fewer than 3 columns, complex, bool,
 *  object). Holds a reference to the array: the view stays valid while this lives (the GIL may be released). */
class PointsArg {
 public:
  explicit PointsArg(const py::handle& object, const char* what = "points");
  pcl_hfl::PointMatrixView view() const;
  /** An owned copy, for the library calls that take a PointMatrix. */
  pcl_hfl::PointMatrix matrix() const { return view(); }
  Eigen::Index rows() const { return rows_; }
  /** Whether the array had to be converted (not viewed). */
  bool converted() const { return converted_; }

 private:
  py::array array_;
  const float* data_ = nullptr;
  Eigen::Index rows_ = 0, stride_ = 3;
  bool converted_ = false;
};

/** A numpy array that owns \p values (moved, not copied). */
template <typename T>
py::array_t<T> toArray(std::vector<T>&& values, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(values));
  py::capsule free_when_done(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(std::move(shape), owned->data(), free_when_done);
}
/** N x 3 float32 rows (copied once out of the matrix). */
py::array_t<float> toArray(const pcl_hfl::PointMatrix& points);
/** A read-only 4 x 4 (or any fixed-size) double matrix, copied. */
py::array_t<double> toArray(const Eigen::MatrixXd& matrix);

/** A float32 vector of \p size values from a 1-D array (converted when needed). \throws InvalidInputError. */
std::vector<float> descriptorArg(const py::handle& object, int size);

/** Options structs from keywords: each keyword sets the attribute of that name of a default-constructed T (bound
 *  with def_readwrite). \throws InvalidInputError for a name T lacks or a value of the wrong type. */
template <typename T>
T optionsFromKwargs(const py::kwargs& kwargs, const char* what) {
  py::object o = py::cast(T());
  for (const auto& item : kwargs) {
    const std::string key = py::str(item.first);
    if (key.empty() || key[0] == '_' || !py::hasattr(o, key.c_str()))
      throw pcl_hfl::InvalidInputError(std::string(what) + " has no option '" + key + "'");
    try {
      py::setattr(o, key.c_str(), item.second);
    } catch (py::error_already_set& e) {  // a value of the wrong type: a bad option like an out-of-range one
      if (!e.matches(PyExc_TypeError)) throw;
      const std::string type = py::str(py::type::of(py::getattr(o, key.c_str())).attr("__name__"));
      throw pcl_hfl::InvalidInputError(std::string(what) + " option '" + key + "': " +
                                       std::string(py::repr(item.second)) + " is not a valid " + type + " value");
    }
  }
  return o.cast<T>();
}

/** A path argument: str or os.PathLike. */
std::string pathArg(const py::handle& object);

void bindErrors(py::module_& m);
void bindFiles(py::module_& m);
void bindModel(py::module_& m);
void bindRetrieval(py::module_& m);
void bindGeometry(py::module_& m);
void bindEvaluation(py::module_& m);

}  // namespace pcl_hfl_python
