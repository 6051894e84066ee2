// The extension module gpis_grasp._core: one bind_<module>() per C++ module.
#include <pybind11/pybind11.h>

#include <exception>

#include "robot/description.hpp"

namespace py = pybind11;

void bind_gpis(py::module_& m);
void bind_sparse_gpis(py::module_& m);
void bind_controller(py::module_& m);
void bind_sim(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "gpis-grasp C++ core: Gaussian-process implicit surfaces, robot kinematics, control, simulation";
  // A URDF that cannot be read, for the robot model and the simulated world alike.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const gpis_grasp::robot::FileNotFound& e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    }
  });
  bind_gpis(m);
  bind_sparse_gpis(m);
  bind_controller(m);
  bind_sim(m);
}
