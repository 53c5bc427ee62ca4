// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl._pcl_hfl: the Python binding of the inference library (never the training library: no LibTorch, so
// `import pcl_hfl` stays fast). The package's pure-Python parts live in python/pcl_hfl/.
#include <pcl_hfl/threading.h>

#include "bindings.h"

namespace pcl_hfl_python {

namespace {

// The Python classes of the library's exceptions (created once, kept for the life of the interpreter).
struct ErrorClasses {
  PyObject* error = nullptr;
  PyObject* invalid_input = nullptr;
  PyObject* io = nullptr;
  PyObject* format = nullptr;
  PyObject* model = nullptr;
};
ErrorClasses errors;

PyObject* newErrorClass(py::module_& m, const char* name, const char* doc, py::tuple bases) {
  const std::string qualified = std::string("pcl_hfl.") + name;
  PyObject* cls = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr);
  if (!cls) throw py::error_already_set();
  m.add_object(name, py::handle(cls));  // the module holds a reference; so does `errors`
  return cls;
}

}  // namespace

void bindErrors(py::module_& m) {
  py::object base = py::reinterpret_borrow<py::object>(PyExc_Exception);
  errors.error = newErrorClass(m, "Error", "Base of every error the pcl_hfl library raises.", py::make_tuple(base));
  py::handle error(errors.error);
  py::handle value_error(PyExc_ValueError), os_error(PyExc_OSError), runtime_error(PyExc_RuntimeError);
  errors.invalid_input = newErrorClass(
      m, "InvalidInputError", "Something unusable was passed: an empty cloud, NaN, a bad option value or shape.",
      py::make_tuple(error, value_error));
  errors.io = newErrorClass(m, "IOError", "A file could not be opened, read or written.",
                            py::make_tuple(error, os_error));
  errors.format = newErrorClass(
      m, "FormatError", "A file was read but its content is not what it claims to be (truncated, corrupt, foreign).",
      py::make_tuple(error, value_error));
  errors.model = newErrorClass(
      m, "ModelError", "Weights or configuration do not fit the model (missing key, shape, dimension, identity).",
      py::make_tuple(error, runtime_error));
  // The library's one-line message, unchanged, under the class of its C++ type.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const pcl_hfl::InvalidInputError& e) {
      PyErr_SetString(errors.invalid_input, e.what());
    } catch (const pcl_hfl::IOError& e) {
      PyErr_SetString(errors.io, e.what());
    } catch (const pcl_hfl::FormatError& e) {
      PyErr_SetString(errors.format, e.what());
    } catch (const pcl_hfl::ModelError& e) {
      PyErr_SetString(errors.model, e.what());
    } catch (const pcl_hfl::Exception& e) {
      PyErr_SetString(errors.error, e.what());
    }
  });
}

PointsArg::PointsArg(const py::handle& object, const char* what) {
  if (!py::isinstance<py::array>(object))
    throw pcl_hfl::InvalidInputError(std::string(what) + " must be a numpy array of shape (N, 3), not " +
                                     std::string(py::str(py::type::handle_of(object).attr("__name__"))));
  array_ = py::reinterpret_borrow<py::array>(object);
  if (array_.ndim() != 2 || array_.shape(1) < 3)
    throw pcl_hfl::InvalidInputError(std::string(what) + " must have shape (N, 3) (N rows of x, y, z; further columns " +
                                     "are ignored), not " + std::string(py::str(object.attr("shape"))));
  const char kind = array_.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw pcl_hfl::InvalidInputError(std::string(what) + " must be real numbers (float32 or float64), not dtype " +
                                     std::string(py::str(array_.dtype())));
  const bool in_place = array_.dtype().is(py::dtype::of<float>()) && array_.strides(1) == py::ssize_t(sizeof(float)) &&
                        array_.strides(0) % py::ssize_t(sizeof(float)) == 0 &&
                        (array_.shape(0) <= 1 || array_.strides(0) >= py::ssize_t(3 * sizeof(float))) &&
                        (array_.flags() & py::detail::npy_api::NPY_ARRAY_ALIGNED_);
  if (!in_place) {
    array_ = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(array_);
    if (!array_) throw py::error_already_set();
    converted_ = true;
  }
  data_ = static_cast<const float*>(array_.data());
  rows_ = static_cast<Eigen::Index>(array_.shape(0));
  stride_ = rows_ > 1 ? static_cast<Eigen::Index>(array_.strides(0) / py::ssize_t(sizeof(float)))
                      : static_cast<Eigen::Index>(array_.shape(1));
}

pcl_hfl::PointMatrixView PointsArg::view() const {
  static const float kNoPoint[3] = {0, 0, 0};  // a valid address for an empty view
  return Eigen::Map<const pcl_hfl::PointMatrix, 0, Eigen::OuterStride<>>(rows_ ? data_ : kNoPoint, rows_, 3,
                                                                          Eigen::OuterStride<>(stride_));
}

py::array_t<float> toArray(const pcl_hfl::PointMatrix& points) {
  std::vector<float> values(points.data(), points.data() + points.size());
  return toArray(std::move(values), {static_cast<py::ssize_t>(points.rows()), 3});
}

py::array_t<double> toArray(const Eigen::MatrixXd& matrix) {
  py::array_t<double> out({static_cast<py::ssize_t>(matrix.rows()), static_cast<py::ssize_t>(matrix.cols())});
  auto view = out.mutable_unchecked<2>();
  for (Eigen::Index r = 0; r < matrix.rows(); ++r)
    for (Eigen::Index c = 0; c < matrix.cols(); ++c) view(r, c) = matrix(r, c);
  return out;
}

std::vector<float> descriptorArg(const py::handle& object, int size) {
  auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(object);
  if (!a) throw pcl_hfl::InvalidInputError("a descriptor must be an array of " + std::to_string(size) + " floats");
  if (a.ndim() != 1 || a.shape(0) != size)
    throw pcl_hfl::InvalidInputError("a descriptor must have shape (" + std::to_string(size) + ",), not " +
                                     std::string(py::str(a.attr("shape"))));
  return std::vector<float>(a.data(), a.data() + size);
}

std::string pathArg(const py::handle& object) {
  py::object fspath = py::module_::import("os").attr("fspath");
  return py::str(fspath(object));
}

}  // namespace pcl_hfl_python

PYBIND11_MODULE(_pcl_hfl, m) {
  namespace py = pybind11;
  using namespace pcl_hfl_python;
  m.doc() = "HOTFormerLoc place recognition on the CPU (the pcl_hfl C++ library). See the pcl_hfl package.";
  bindErrors(m);
  // The tools' default (tools/model_tool_options.cpp): $OMP_NUM_THREADS, else all cores. The products split their
  // sums by thread count, so this is also what makes describe() equal pcl_hfl_describe's output bit for bit.
  pcl_hfl::setNumThreads(0);
  m.def("set_num_threads", &pcl_hfl::setNumThreads, py::arg("n"),
        "Threads of the network's kernels, the BLAS and the library's loops, for the whole process; n <= 0: "
        "OMP_NUM_THREADS if set, else the number of cores. Returns the count in effect.");
  m.def("get_num_threads", &pcl_hfl::getNumThreads, "The thread count in effect (set_num_threads).");
  bindFiles(m);
  bindModel(m);
  bindRetrieval(m);
  bindGeometry(m);
  bindEvaluation(m);
}
