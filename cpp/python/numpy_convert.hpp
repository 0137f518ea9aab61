// Conversions between numpy arrays and Eigen / raw buffers, with ValueErrors that name the
// argument and the expected shape. Shared by the bind_<part>.cpp files of every folder.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <cmath>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

namespace rtsceres::python {

namespace py = pybind11;
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline std::string shape_string(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

/// A float64 C-contiguous view of `obj`; ValueError naming `name` if it is not numeric. Converted
/// by numpy's C API (no Python-level call): this runs on every argument of every batched call.
inline DoubleArray as_double_array(py::handle obj, const std::string& name) {
  DoubleArray a = DoubleArray::ensure(obj);
  if (!a) throw py::value_error(name + " must be a number or an array of numbers");
  return a;
}

/// The value of a Python float (numpy.float64 included, a subclass) or of a 0-d native float64
/// array in `value`, and true; false for anything else, which the caller then converts the
/// general way (as_double_array, broadcast). The one-element fast path of the batched calls: a
/// float costs no array conversion and no broadcast.
inline bool scalar_double(py::handle obj, double& value) {
  PyObject* p = obj.ptr();
  if (PyFloat_Check(p)) {
    value = PyFloat_AS_DOUBLE(p);
    return true;
  }
  if (py::isinstance<py::array_t<double>>(obj)) {  // float64 in native byte order only
    const auto a = py::reinterpret_borrow<py::array>(obj);
    if (a.ndim() == 0) {
      value = *static_cast<const double*>(a.data());
      return true;
    }
  }
  return false;
}

/// True if every one of the n values is finite; a bit test that vectorises (no branch per value).
inline bool all_finite(const double* p, std::size_t n) {
  constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL;
  std::uint64_t bad = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, p + i, sizeof bits);
    bad |= static_cast<std::uint64_t>((bits & kExponent) == kExponent);
  }
  return bad == 0;
}

inline void require_finite_array(const DoubleArray& a, const std::string& name) {
  if (!all_finite(a.data(), static_cast<std::size_t>(a.size())))
    throw py::value_error(name + " contains NaN or Inf; pass finite values");
}

/// A fixed-size Eigen matrix from an array of exactly that shape.
template <int Rows, int Cols>
Eigen::Matrix<double, Rows, Cols> to_fixed(py::handle obj, const std::string& name) {
  DoubleArray a = as_double_array(obj, name);
  const bool vector_shape = Cols == 1 && a.ndim() == 1 && a.shape(0) == Rows;
  const bool matrix_shape = a.ndim() == 2 && a.shape(0) == Rows && a.shape(1) == Cols;
  if (!(vector_shape || matrix_shape)) {
    const std::string expected =
        Cols == 1 ? "(" + std::to_string(Rows) + ",)" : "(" + std::to_string(Rows) + ", " + std::to_string(Cols) + ")";
    throw py::value_error(name + " must have shape " + expected + ", got " + shape_string(a));
  }
  require_finite_array(a, name);
  Eigen::Matrix<double, Rows, Cols> m;
  for (int r = 0; r < Rows; ++r)
    for (int c = 0; c < Cols; ++c) m(r, c) = a.data()[r * Cols + c];
  return m;
}

/// A numpy array holding a copy of an Eigen matrix (row-major; vectors become 1-D).
template <typename Derived>
py::array_t<double> to_numpy(const Eigen::MatrixBase<Derived>& m) {
  const auto rows = static_cast<py::ssize_t>(m.rows()), cols = static_cast<py::ssize_t>(m.cols());
  py::array_t<double> out = cols == 1 ? py::array_t<double>({rows}) : py::array_t<double>({rows, cols});
  double* o = out.mutable_data();
  for (py::ssize_t r = 0; r < rows; ++r)
    for (py::ssize_t c = 0; c < cols; ++c) o[r * cols + c] = m(r, c);
  return out;
}

/// Point sets as (N, Dim) arrays -> Eigen Dim x N (points as columns).
template <int Dim>
Eigen::Matrix<double, Dim, Eigen::Dynamic> to_points(py::handle obj, const std::string& name) {
  DoubleArray a = as_double_array(obj, name);
  if (a.ndim() != 2 || a.shape(1) != Dim)
    throw py::value_error(name + " must have shape (N, " + std::to_string(Dim) + "), got " + shape_string(a));
  require_finite_array(a, name);
  return Eigen::Map<const Eigen::Matrix<double, Dim, Eigen::Dynamic>>(a.data(), Dim, a.shape(0));
}

/// One argument of a broadcast: `size` float64 values, one per element of the common shape, in C
/// order. They are the caller's own array when it already has that shape (no copy), else a copy
/// made in C++ with stride 0 along the dimensions the argument is broadcast over.
struct BroadcastOperand {
  py::object owner;             // keeps the caller's array alive while `direct` points into it
  const double* direct = nullptr;
  std::vector<double> storage;  // the broadcast copy, when one is needed
  const double* data() const { return direct ? direct : storage.data(); }
};

/// Arguments broadcast together the numpy way: the common shape, its element count and one
/// contiguous operand per argument. Done in C++, without numpy's Python-level broadcast_arrays.
struct Broadcast {
  std::vector<py::ssize_t> shape;
  std::vector<BroadcastOperand> arrays;
  std::size_t size = 0;
};

namespace detail {

/// The values of `a` over `shape` (which `a` broadcasts to) in C order, by element strides.
inline void broadcast_copy(const py::array& a, const std::vector<py::ssize_t>& shape, std::vector<double>& out) {
  const auto nd = static_cast<py::ssize_t>(shape.size());
  const py::ssize_t offset = nd - a.ndim();
  std::vector<py::ssize_t> strides(shape.size(), 0), index(shape.size(), 0);
  for (py::ssize_t d = offset; d < nd; ++d)
    if (a.shape(d - offset) != 1) strides[d] = a.strides(d - offset);
  const char* base = static_cast<const char*>(a.data());
  const char* p = base;
  for (double& value : out) {
    std::memcpy(&value, p, sizeof value);
    for (py::ssize_t d = nd - 1; d >= 0; --d) {  // odometer: the last index runs fastest
      p += strides[d];
      if (++index[d] < shape[d]) break;
      p -= strides[d] * shape[d];
      index[d] = 0;
    }
  }
}

}  // namespace detail

/// Broadcasts `args` (name, object) together; ValueError naming the arguments if their shapes do
/// not broadcast, or naming one that is not numeric or (with `check_finite`) holds NaN or Inf.
inline Broadcast broadcast(const std::vector<std::pair<std::string, py::object>>& args, bool check_finite = true) {
  using FloatArray = py::array_t<double, py::array::forcecast>;  // any strides: read through them
  std::vector<FloatArray> converted;
  converted.reserve(args.size());
  Broadcast b;
  for (const auto& [name, obj] : args) {
    FloatArray a = FloatArray::ensure(obj);
    if (!a) throw py::value_error(name + " must be a number or an array of numbers");
    const auto nd_a = static_cast<std::size_t>(a.ndim());
    if (nd_a > b.shape.size()) b.shape.insert(b.shape.begin(), nd_a - b.shape.size(), 1);
    converted.push_back(std::move(a));
  }
  const auto nd = static_cast<py::ssize_t>(b.shape.size());
  for (const FloatArray& a : converted)
    for (py::ssize_t d = 0; d < a.ndim(); ++d) {
      py::ssize_t& common = b.shape[static_cast<std::size_t>(nd - a.ndim() + d)];
      const py::ssize_t extent = a.shape(d);
      if (common == 1) {
        common = extent;
      } else if (extent != 1 && extent != common) {
        std::string names, shapes;
        for (std::size_t i = 0; i < args.size(); ++i) {
          names += (i ? ", " : "") + args[i].first;
          shapes += (i ? ", " : "") + shape_string(converted[i]);
        }
        throw py::value_error(names + " cannot be broadcast together: shapes " + shapes);
      }
    }
  b.size = 1;
  for (py::ssize_t extent : b.shape) b.size *= static_cast<std::size_t>(extent);
  b.arrays.resize(args.size());
  for (std::size_t i = 0; i < args.size(); ++i) {
    const FloatArray& a = converted[i];
    BroadcastOperand& operand = b.arrays[i];
    const bool full = a.ndim() == nd && std::equal(b.shape.begin(), b.shape.end(), a.shape());
    if (full && (a.flags() & py::array::c_style)) {
      operand.owner = a;
      operand.direct = a.data();
    } else if (a.size() == 1) {
      operand.storage.assign(b.size, *a.data());   // a number (or one element) for every element
    } else {
      operand.storage.resize(b.size);
      if (b.size > 0) detail::broadcast_copy(a, b.shape, operand.storage);
    }
    if (check_finite && !all_finite(operand.data(), b.size))
      throw py::value_error(args[i].first + " contains NaN or Inf; pass finite values");
  }
  return b;
}

/// A new uninitialised C-contiguous float64 array of shape `dims` (at most 32 dimensions), made
/// by numpy's C API directly: py::array_t's constructor allocates vectors of the shape and the
/// strides, which in a one-element call cost as much as the computation.
inline py::array_t<double> new_double_array(std::initializer_list<py::ssize_t> dims) {
  auto& api = py::detail::npy_api::get();
  Py_intptr_t shape[32];
  int nd = 0;
  for (py::ssize_t d : dims) shape[nd++] = static_cast<Py_intptr_t>(d);
  PyObject* a = api.PyArray_NewFromDescr_(api.PyArray_Type_, api.PyArray_DescrFromType_(py::detail::npy_api::NPY_DOUBLE_),
                                          nd, shape, nullptr, nullptr, 0, nullptr);
  if (!a) throw py::error_already_set();
  return py::reinterpret_steal<py::array_t<double>>(a);
}

/// An uninitialised float64 array of `shape` followed by `trailing` dimensions.
inline py::array_t<double> empty_array(std::vector<py::ssize_t> shape, const std::vector<py::ssize_t>& trailing) {
  shape.insert(shape.end(), trailing.begin(), trailing.end());
  return py::array_t<double>(shape);
}

}  // namespace rtsceres::python
