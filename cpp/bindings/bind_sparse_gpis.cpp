// Bindings of cpp/gpis/sparse_gpis: the GPIS of local experts for many observations.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "bindings/gp_bindings.hpp"
#include "gpis/sparse_gpis.hpp"

namespace py = pybind11;
using namespace py::literals;
using gpis_grasp::bindings::def_gp_methods;
using namespace gpis_grasp::gpis;
using gpis_grasp::PointsRef;
using gpis_grasp::RowMatrixXd;

namespace {

SparseGrid make_grid(double cell_size, double overlap, double margin,
                     const std::optional<Eigen::VectorXd>& origin) {
  SparseGrid g;
  g.cell_size = cell_size;
  g.overlap = overlap;
  g.margin = margin;
  if (origin) g.origin = *origin;
  return g;
}

}  // namespace

void bind_sparse_gpis(py::module_& m) {
  m.def(
      "_check_add",
      [](const PointsRef& points, const std::optional<RowMatrixXd>& normals,
         const std::optional<Eigen::VectorXd>& values, const Eigen::VectorXd& value_noise,
         const RowMatrixXd& gradient_noise, const std::optional<RowMatrixXd>& point_covariance) {
        check_observation_points(points, 0);
        make_observations(points, normals, values, value_noise, gradient_noise);
        if (point_covariance) {
          check_point_covariance(*point_covariance, points.rows(), points.cols());
        }
      },
      "points"_a, "normals"_a, "values"_a, "value_noise"_a, "gradient_noise"_a,
      "point_covariance"_a, py::call_guard<py::gil_scoped_release>(),
      "Raises ValueError for what an add of these observations would refuse (nothing is kept).");
  py::class_<SparseGpis, Potential, py::smart_holder> sparse(
      m, "SparseGPIS",
      "GPIS of local exact GPs on a grid of cells blended by a smooth partition of unity (C++ "
      "core). Use gpis_grasp.SparseGPIS, which adds argument broadcasting and warnings.");
  sparse
      .def(py::init([](const Kernel& k, double bias, double cell_size, double overlap,
                       double margin, const std::optional<Eigen::VectorXd>& origin) {
             return std::make_shared<SparseGpis>(k, bias, nullptr,
                                                 make_grid(cell_size, overlap, margin, origin));
           }),
           "kernel"_a, "prior_mean"_a = 1.0, "cell_size"_a = 0.0, "overlap"_a = 0.25,
           "margin"_a = -1.0, "origin"_a = py::none())
      .def(
          py::init([](const Kernel& k, std::shared_ptr<Potential> prior, double cell_size,
                      double overlap, double margin, const std::optional<Eigen::VectorXd>& origin) {
            if (!prior) throw std::invalid_argument("prior_mean must be a number or a Potential");
            return std::make_shared<SparseGpis>(k, 0.0, std::move(prior),
                                                make_grid(cell_size, overlap, margin, origin));
          }),
          "kernel"_a, "prior_mean"_a, "cell_size"_a = 0.0, "overlap"_a = 0.25, "margin"_a = -1.0,
          "origin"_a = py::none())
      .def(py::init([](const SparseGpis& other) { return std::make_shared<SparseGpis>(other); }),
           "other"_a, "A copy of another SparseGPIS.")
      .def("_add", &SparseGpis::add, "points"_a, "normals"_a, "values"_a, "value_noise"_a,
           "gradient_noise"_a, "point_covariance"_a, py::call_guard<py::gil_scoped_release>())
      .def("set_hyperparameters", &SparseGpis::set_hyperparameters, "hyperparameters"_a,
           py::call_guard<py::gil_scoped_release>(), "Refit every cell with other hyperparameters.")
      .def_property_readonly("hyperparameters", &SparseGpis::hyperparameters)
      .def_property_readonly("cell_size", [](const SparseGpis& g) { return g.grid().cell_size; })
      .def_property_readonly("overlap", [](const SparseGpis& g) { return g.grid().overlap; })
      .def_property_readonly("margin", [](const SparseGpis& g) { return g.grid().margin; })
      .def_property_readonly("origin",
                             [](const SparseGpis& g) -> std::optional<Eigen::VectorXd> {
                               if (g.grid().origin.size() == 0) return std::nullopt;
                               return g.grid().origin;
                             })
      .def_property_readonly("num_observations", &SparseGpis::num_observations)
      .def_property_readonly("num_cells", &SparseGpis::num_cells)
      .def_property_readonly("coarse_cell_size", &SparseGpis::coarse_cell_size,
                             "The coarse level's cell edge; 0 when it is not used.")
      .def_property_readonly("num_coarse_cells", &SparseGpis::num_coarse_cells)
      .def_property_readonly("max_cell_observations", &SparseGpis::max_cell_observations)
      .def_property_readonly("total_cell_observations", &SparseGpis::total_cell_observations)
      .def_property_readonly("memory_bytes", &SparseGpis::memory_bytes)
      .def_property_readonly("dim", &SparseGpis::dim)
      .def_property_readonly("jitter", &SparseGpis::jitter)
      .def(
          "_chosen_grid",
          [](const SparseGpis& g, const PointsRef& points) {
            const bool dim_ok =
                g.dim() > 0 ? points.cols() == g.dim() : points.cols() >= 1 && points.cols() <= 3;
            if (points.rows() == 0 || !dim_ok) {
              throw std::invalid_argument("points must be (N, dim) with N >= 1");
            }
            if (!points.allFinite()) throw std::invalid_argument("points holds NaN or inf");
            const SparseGrid c = g.chosen_grid(points);
            return py::make_tuple(c.cell_size, c.overlap, c.margin, c.origin);
          },
          "points"_a,
          "The grid (cell_size, overlap, margin, origin) a first add of these points fixes.")
      .def(
          "_coarse_grid",
          [](const SparseGpis& g) {
            const SparseGrid c = g.coarse_grid(g.grid());
            return py::make_tuple(c.cell_size, c.overlap, c.margin);
          },
          "The coarse level's (cell_size, overlap, margin) for this GP's grid and "
          "hyperparameters "
          "(cell_size 0: no coarse level); its thinning voxel is a third of its cell.");
  def_gp_methods<SparseGpis>(sparse);
}
