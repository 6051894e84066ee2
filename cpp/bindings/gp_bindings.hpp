#pragma once
// The Python methods GPIS and SparseGPIS share: the posterior at queries, the kernel and prior
// mean, and the observations out and back in (for pickling and restoring).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <utility>

#include "bindings/numpy_views.hpp"
#include "gpis/exact_gp.hpp"
#include "gpis/observations.hpp"

namespace gpis_grasp::bindings {

// What was asked for is an array, even of an empty batch (shape (0, ...)); what was not is None.
// Matrices that were not asked for have no columns (d >= 1 otherwise).
inline py::object hessian_view(RowMatrixXd&& h, int d) {
  if (h.cols() == 0) return py::none();
  const auto m = h.rows();
  return to_numpy(std::move(h), {m, d, d}, false);
}

inline py::object vector_view(Eigen::VectorXd&& v, bool requested) {
  if (!requested) return py::none();
  const auto m = v.size();
  return to_numpy(std::move(v), {m}, false);
}

inline py::object matrix_view(RowMatrixXd&& g) {
  if (g.cols() == 0) return py::none();
  const auto r = g.rows(), c = g.cols();
  return to_numpy(std::move(g), {r, c}, false);
}

/// Defines predict, kernel, prior_mean, observations, _add_observations and _take_warnings on
/// the class of a GP (gpis::Gpis or gpis::SparseGpis).
template <class GP, class PyClass>
void def_gp_methods(PyClass& cls) {
  using namespace pybind11::literals;
  using gpis::Observations;
  using gpis::Prediction;
  cls.def(
         "predict",
         [](const GP& g, const PointsRef& queries, bool gradient, bool hessian, bool variance) {
           Prediction p;
           {
             py::gil_scoped_release release;
             p = g.predict(queries, gradient, hessian, variance);
           }
           py::object out = py::module_::import("types").attr("SimpleNamespace")();
           out.attr("mean") = vector_view(std::move(p.mean), true);
           out.attr("gradient") = matrix_view(std::move(p.gradient));
           out.attr("hessian") = hessian_view(std::move(p.hessian), g.dim());
           out.attr("variance") = vector_view(std::move(p.variance), variance);
           return out;
         },
         "queries"_a, "gradient"_a = true, "hessian"_a = false, "variance"_a = true,
         "Posterior mean (M,), gradient (M, d), Hessian (M, d, d) and variance (M,) at queries "
         "(M, d); what was not asked for is None.")
      .def_property_readonly("kernel",
                             [](const GP& g) -> py::object {
                               // As its concrete class (SquaredExponential, ...), not the base.
                               const gpis::Kernel& k = g.kernel();
                               return py::module_::import("gpis_grasp._core")
                                   .attr(k.name().c_str())(k.length_scale(), k.variance());
                             })
      .def_property_readonly("prior_mean",
                             [](const GP& g) -> py::object {
                               if (g.prior_mean()) return py::cast(g.prior_mean());
                               return py::float_(g.bias());
                             })
      .def_property_readonly("observations",
                             [](const GP& g) {
                               const Observations& o = g.observations();
                               py::dict d;
                               d["points"] = o.points;
                               d["normals"] = o.normals;
                               d["has_normal"] = Eigen::VectorXi(o.has_normal).cast<bool>().eval();
                               d["values"] = o.values;
                               d["value_noise"] = o.value_noise;
                               d["gradient_noise"] = o.gradient_noise;
                               d["input_noise"] = o.input_noise;
                               return d;
                             })
      .def(
          "_add_observations",
          [](GP& g, const RowMatrixXd& points, const RowMatrixXd& normals,
             const Eigen::VectorXi& has_normal, const Eigen::VectorXd& values,
             const Eigen::VectorXd& value_noise, const RowMatrixXd& gradient_noise,
             const Eigen::VectorXd& input_noise) {
            Observations o{points,      normals,        has_normal, values,
                           value_noise, gradient_noise, input_noise};
            py::gil_scoped_release release;
            g.add_observations(o);
          },
          "points"_a, "normals"_a, "has_normal"_a, "values"_a, "value_noise"_a, "gradient_noise"_a,
          "input_noise"_a,
          "Conditions on observations as observations() returns them (for restoring a saved GPIS).")
      .def("_take_warnings", &GP::take_warnings);
}

}  // namespace gpis_grasp::bindings
