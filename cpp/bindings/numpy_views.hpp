#pragma once
// Helpers for handing Eigen results to numpy without copies.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <utility>
#include <vector>

namespace gpis_grasp::bindings {

namespace py = pybind11;

/// Moves an Eigen object to the heap and returns a numpy array over its data with the given shape
/// (C order); the array owns the object through a capsule. An empty object gives None when
/// none_if_empty.
template <class EigenT>
py::object to_numpy(EigenT&& m, std::vector<py::ssize_t> shape, bool none_if_empty = true) {
  using T = std::decay_t<EigenT>;
  if (none_if_empty && m.size() == 0) return py::none();
  auto* heap = new T(std::forward<EigenT>(m));
  py::capsule owner(heap, [](void* p) { delete static_cast<T*>(p); });
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t s = sizeof(double);
  for (std::size_t k = shape.size(); k-- > 0;) {
    strides[k] = s;
    s *= shape[k];
  }
  return py::array_t<double>(shape, strides, heap->data(), owner);
}

}  // namespace gpis_grasp::bindings
