// The extension module gpis_grasp._core: one bind_<module>() per C++ module.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_gpis(py::module_& m);
void bind_controller(py::module_& m);
void bind_sim(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "gpis-grasp C++ core: Gaussian-process implicit surfaces, robot kinematics, control, simulation";
  bind_gpis(m);
  bind_controller(m);
  bind_sim(m);
}
