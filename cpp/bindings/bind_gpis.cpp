// Bindings of cpp/gpis: kernels, potentials and the GPIS.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "bindings/gp_bindings.hpp"
#include "gpis/factor_storage.hpp"
#include "gpis/gpis.hpp"
#include "gpis/kernel.hpp"
#include "gpis/linalg.hpp"
#include "gpis/potential.hpp"
#include "gpis/shapes.hpp"
#include "gpis/winding.hpp"

namespace py = pybind11;
using namespace py::literals;
using gpis_grasp::bindings::def_gp_methods;
using gpis_grasp::bindings::hessian_view;
using gpis_grasp::bindings::matrix_view;
using namespace gpis_grasp::gpis;
using gpis_grasp::PointsRef;
using gpis_grasp::RowMatrixXd;

namespace {

/// A hyperparameter for people: 4 significant digits, 0.05 rather than 0.050000.
std::string readable(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

/// Lets Python classes implement Potential (kept alive by the C++ holders that share it): they
/// define dim() and evaluate_batch(points (n, d), gradient: bool, hessian: bool) -> (value,
/// gradient|None, hessian|None).
class PyPotential : public Potential, public py::trampoline_self_life_support {
 public:
  int dim() const override { PYBIND11_OVERRIDE_PURE(int, Potential, dim, ); }

  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override {
    py::gil_scoped_acquire gil;
    py::function f = py::get_override(static_cast<const Potential*>(this), "evaluate_batch");
    if (!f) throw std::runtime_error("a Python Potential must define evaluate_batch()");
    const int d = dim();
    py::array_t<double> pts({py::ssize_t(n), py::ssize_t(d)});
    std::copy(x, x + n * d, pts.mutable_data());
    py::tuple res = f(pts, gradient != nullptr, hessian != nullptr);
    if (res.size() != 3) throw std::runtime_error("evaluate_batch must return a 3-tuple");
    auto take = [&](py::handle h, double* out, py::ssize_t count, const char* what) {
      if (!out) return;
      auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(h);
      if (!a || a.size() != count) {
        throw std::runtime_error(std::string("evaluate_batch returned a ") + what +
                                 " of the wrong size: expected " + std::to_string(count) +
                                 " numbers");
      }
      std::copy(a.data(), a.data() + count, out);
    };
    take(res[0], value, n, "value");
    take(res[1], gradient, n * d, "gradient");
    take(res[2], hessian, n * d * d, "hessian");
  }
};

/// radial() takes a finite squared distance r2 >= 0, within the kernel's range (the thin plate's
/// r^3 overflows beyond Kernel::max_coordinate()).
void check_squared_distance(const Kernel& k, double r2) {
  if (!(r2 >= 0.0) || !std::isfinite(r2)) {
    throw std::invalid_argument("r2 must be a finite squared distance >= 0, got " + readable(r2));
  }
  const double limit = k.max_coordinate();
  if (std::isfinite(limit) && r2 > limit * limit) {
    throw std::invalid_argument("r2 " + readable(r2) +
                                " is beyond (1e49 x the radius)^2, where the " + k.name() +
                                " kernel's r^3 overflows");
  }
}

}  // namespace

void bind_gpis(py::module_& m) {
  py::class_<Kernel> kernel(
      m, "Kernel",
      "A stationary isotropic covariance k(x, x') = variance * psi(|x - x'| / "
      "length_scale), with the derivatives gradient observations need.");
  kernel.def_property_readonly("length_scale", &Kernel::length_scale)
      .def_property_readonly("variance", &Kernel::variance, "k(x, x): the prior variance of f.")
      .def_property_readonly("name", &Kernel::name)
      .def("with_parameters", &Kernel::with_parameters, "length_scale"_a, "variance"_a,
           "A kernel of the same kind with other hyperparameters.")
      .def(
          "radial",
          [](const Kernel& k, double r2) {
            check_squared_distance(k, r2);
            const Radial g = k.radial(r2);
            return py::make_tuple(g.g0, g.g1, g.g2, g.g3);
          },
          "r2"_a,
          "(phi, g1, g2, g3) at squared distance r2: d_a phi = g1 d_a, d_a d_b phi = g1 delta_ab + "
          "g2 d_a d_b, and so on (see kernel.hpp).")
      .def(
          "radial_dlog_length_scale",
          [](const Kernel& k, double r2) {
            check_squared_distance(k, r2);
            const Radial g = k.radial_dlog_length_scale(r2);
            return py::make_tuple(g.g0, g.g1, g.g2);
          },
          "r2"_a, "d/dlog(length_scale) of (phi, g1, g2) in the same radial form.")
      .def("covariance", &Kernel::covariance, "a"_a, "b"_a,
           "Prior covariance K[i, j] = k(a_i, b_j) of values, shape (Na, Nb).")
      .def("joint_covariance", &Kernel::joint_covariance, "points"_a, "gradients"_a = true,
           "Prior joint covariance of [f, grad f] per point, shape (N (1+d), N (1+d)).")
      .def("__repr__",
           [](const Kernel& k) {
             // Named as the constructor names them: a thin plate has a radius.
             const char* scale = k.type() == Kernel::Type::ThinPlate ? "radius" : "length_scale";
             return k.name() + "(" + scale + "=" + readable(k.length_scale()) +
                    ", variance=" + readable(k.variance()) + ")";
           })
      // Pickles as the concrete class and its two hyperparameters (for Dask workers,
      // multiprocessing).
      .def("__reduce__", [](const Kernel& k) -> py::tuple {
        // By kind, not by Python class: a kernel handed out as the base class pickles too.
        const py::object cls = py::module_::import("gpis_grasp._core").attr(k.name().c_str());
        return py::make_tuple(cls, py::make_tuple(k.length_scale(), k.variance()));
      });

  py::class_<SquaredExponential, Kernel>(m, "SquaredExponential",
                                         "The paper's kernel variance * exp(-r^2 / (2 l^2)).")
      .def(py::init<double, double>(), "length_scale"_a, "variance"_a = 1.0);
  py::class_<ThinPlate, Kernel>(m, "ThinPlate",
                                "Williams & Fitzgibbon's variance (2 r^3 - 3 R r^2 + R^3) / R^3; "
                                "choose the radius R at least the diameter of the region.")
      .def(py::init<double, double>(), "radius"_a, "variance"_a = 1.0)
      .def_property_readonly("radius", &Kernel::length_scale);
  py::class_<Matern52, Kernel>(m, "Matern52",
                               "Matern 5/2: variance (1 + a r + a^2 r^2 / 3) exp(-a r), "
                               "a = sqrt(5) / l.")
      .def(py::init<double, double>(), "length_scale"_a, "variance"_a = 1.0);

  py::class_<PotentialValues>(m, "PotentialValues")
      .def_property_readonly("value",
                             [](const PotentialValues& p) { return Eigen::VectorXd(p.value); })
      .def_property_readonly("gradient",
                             [](const PotentialValues& p) -> py::object {
                               return matrix_view(RowMatrixXd(p.gradient));
                             })
      .def_property_readonly("hessian", [](const PotentialValues& p) -> py::object {
        const int d = static_cast<int>(
            p.gradient.cols() ? p.gradient.cols() : std::lround(std::sqrt(p.hessian.cols())));
        return hessian_view(RowMatrixXd(p.hessian), d);
      });

  py::class_<Potential, PyPotential, py::smart_holder>(
      m, "Potential",
      "A scalar potential on R^d: f = 0 on the surface, < 0 inside, > 0 outside. Subclass it in "
      "Python by defining dim() and evaluate_batch(points, gradient, hessian).")
      .def(py::init<>())
      .def("dim", &Potential::dim)
      .def("evaluate", &Potential::evaluate, "points"_a, "gradient"_a = true, "hessian"_a = false,
           py::call_guard<py::gil_scoped_release>(),
           "Value (N,), gradient (N, d) and Hessian (N, d, d) at points (N, d).");

  py::class_<ConstantPotential, Potential, py::smart_holder>(m, "ConstantPotential",
                                                             "f(x) = value everywhere.")
      .def(py::init<int, double>(), "dim"_a, "value"_a)
      .def_property_readonly("value", &ConstantPotential::constant);

  py::class_<TranslatedPotential, Potential, py::smart_holder>(
      m, "TranslatedPotential",
      "f(x) = inner(x - offset): a shape estimate moved rigidly by a translation (an object that "
      "was pushed). The offset can be set between evaluations; the inner potential is shared, "
      "so updates to it (GPIS.add) show through.")
      .def(py::init([](std::shared_ptr<Potential> inner, const Eigen::VectorXd& offset) {
             return std::make_shared<TranslatedPotential>(
                 std::shared_ptr<const Potential>(std::move(inner)), offset);
           }),
           "inner"_a, "offset"_a)
      .def_property(
          "offset", [](const TranslatedPotential& p) { return Eigen::VectorXd(p.offset()); },
          &TranslatedPotential::set_offset)
      .def_property_readonly("inner", [](const TranslatedPotential& p) {
        return std::const_pointer_cast<Potential>(p.inner());
      });

  py::class_<Hyperparameters>(m, "Hyperparameters")
      .def(py::init<double, double, double, double, double>(), "length_scale"_a, "variance"_a,
           "value_noise_scale"_a = 1.0, "gradient_noise_scale"_a = 1.0, "normal_scale"_a = 1.0)
      .def_readwrite("length_scale", &Hyperparameters::length_scale)
      .def_readwrite("variance", &Hyperparameters::variance)
      .def_readwrite("value_noise_scale", &Hyperparameters::value_noise_scale)
      .def_readwrite("gradient_noise_scale", &Hyperparameters::gradient_noise_scale)
      .def_readwrite("normal_scale", &Hyperparameters::normal_scale)
      .def("__repr__", [](const Hyperparameters& h) {
        return "Hyperparameters(length_scale=" + readable(h.length_scale) +
               ", variance=" + readable(h.variance) +
               ", value_noise_scale=" + readable(h.value_noise_scale) +
               ", gradient_noise_scale=" + readable(h.gradient_noise_scale) +
               ", normal_scale=" + readable(h.normal_scale) + ")";
      });

  py::class_<Gpis, Potential, py::smart_holder> gpis(
      m, "GPIS",
      "Gaussian-process implicit surface (C++ core). Use gpis_grasp.GPIS, which adds argument "
      "broadcasting, warnings and hyperparameter fitting.");
  gpis.def(py::init<const Kernel&, double>(), "kernel"_a, "prior_mean"_a = 1.0)
      .def(py::init([](const Kernel& k, std::shared_ptr<Potential> prior) {
             if (!prior) throw std::invalid_argument("prior_mean must be a number or a Potential");
             return std::make_shared<Gpis>(k, 0.0, std::move(prior));
           }),
           "kernel"_a, "prior_mean"_a)
      .def(py::init([](const Gpis& other) { return std::make_shared<Gpis>(other); }), "other"_a,
           "A copy of another GPIS.")
      .def("_add", &Gpis::add, "points"_a, "normals"_a, "values"_a, "value_noise"_a,
           "gradient_noise"_a, "point_covariance"_a, py::call_guard<py::gil_scoped_release>())
      .def("log_marginal_likelihood", &Gpis::log_marginal_likelihood,
           py::call_guard<py::gil_scoped_release>(), "log p(y | X, theta), R&W eq. 2.30.")
      .def("log_marginal_likelihood_gradient", &Gpis::log_marginal_likelihood_gradient,
           py::call_guard<py::gil_scoped_release>(),
           "d log p / d(log length_scale, log variance, log value_noise_scale, "
           "log gradient_noise_scale, log normal_scale), R&W eq. 5.9.")
      .def("set_hyperparameters", &Gpis::set_hyperparameters, "hyperparameters"_a,
           py::call_guard<py::gil_scoped_release>(), "Refit with other hyperparameters.")
      .def_property_readonly("hyperparameters", &Gpis::hyperparameters)
      .def_property_readonly("num_observations", &Gpis::num_observations)
      .def_property_readonly("num_unknowns", &Gpis::num_unknowns)
      .def_property_readonly("dim", &Gpis::dim)
      .def_property_readonly("jitter", &Gpis::jitter)
      .def_property_readonly("alpha", &Gpis::alpha)
      .def("cholesky_factor", &Gpis::cholesky_factor);
  def_gp_methods<Gpis>(gpis);

  m.def(
      "_cholesky_lower_inplace",
      [](Eigen::Ref<Eigen::MatrixXd> a) {
        if (a.rows() != a.cols()) throw std::invalid_argument("a must be square");
        int info;
        {
          py::gil_scoped_release release;
          info = linalg::cholesky_lower(
              {a.data(), int(a.rows()), int(a.cols()), int(a.outerStride())});
        }
        return info;
      },
      "a"_a.noconvert(),
      "The GP's own Cholesky (LAPACK dpotrf, lower) in place on a Fortran-ordered float64 array; "
      "returns LAPACK's info. For benchmarks.");

  // ---- the factor storage kept for reuse (cpp/gpis/factor_storage.hpp) ----
  m.def("recycled_memory_bytes", &recycled_storage_bytes,
        "Bytes of the Cholesky factor storage that a freed dense GPIS left for the next fit to "
        "write into (one storage of at least 32 MiB at most; 0 when none is kept).");
  m.def("release_recycled_memory", &release_recycled_storage,
        py::call_guard<py::gil_scoped_release>(),
        "Frees the factor storage kept for the next fit (recycled_memory_bytes()) and returns its "
        "bytes. Work that would not fit beside it frees it by itself.");
  m.def("_set_vector_radial_assembly", &set_vector_radial_assembly, "on"_a,
        "Whether Gram matrices of factors of 32 MiB or more are assembled with the kernel's "
        "vectorised radial functions (default True) rather than scalar ones; returns the previous "
        "setting. For benchmarks.");
  m.def("_set_huge_page_storage", &set_huge_page_storage, "on"_a,
        "Whether factor storages of 32 MiB or more mapped from now on are advised to transparent "
        "huge pages (default True); returns the previous setting. For benchmarks.");

  // ---- oriented point clouds (cpp/gpis/winding.hpp) ----
  m.def("winding_numbers", &winding_numbers, "points"_a, "normals"_a, "areas"_a, "queries"_a,
        py::call_guard<py::gil_scoped_release>(),
        "Generalised winding numbers (M,) at queries (M, 3) of points (N, 3) with outward normals "
        "(N, 3), each standing for areas (N,) of surface: about 1 inside a closed, densely "
        "sampled surface and 0 outside (Barill et al. 2018).");

  // ---- analytic shape potentials (cpp/gpis/shapes.hpp): the paper's parametric ISP ----
  m.def(
      "potential_profile",
      [](double u) {
        const ProfileValues p = potential_profile(u);
        return py::make_tuple(p.value, p.first, p.second);
      },
      "u"_a, "(phi, dphi/du, d2phi/du2) of phi(u) = 1 - exp(0.5 - 0.5 (u + 1)^2).");
  py::class_<ShapePotential, Potential, py::smart_holder>(
      m, "ShapePotential",
      "An analytic shape: phi(d(x) / scale) on a smooth signed distance-like d (m), 0 on the "
      "surface, < 0 inside, -> 1 far away.")
      .def_property_readonly("scale", &ShapePotential::scale)
      .def_property_readonly("smoothing", &ShapePotential::smoothing)
      .def("distances", &ShapePotential::distances, "points"_a,
           py::call_guard<py::gil_scoped_release>(),
           "The smooth distance d (N,) at points (N, 3).");
  py::class_<SpherePotential, ShapePotential, py::smart_holder>(m, "SpherePotential",
                                                                "A ball of radius at centre.")
      .def(py::init<const Eigen::Vector3d&, double, double, double>(), "centre"_a, "radius"_a,
           "scale"_a = 0.1, "smoothing"_a = 0.01)
      .def_property_readonly("centre", &SpherePotential::centre)
      .def_property_readonly("radius", &SpherePotential::radius);
  py::class_<CylinderPotential, ShapePotential, py::smart_holder>(
      m, "CylinderPotential", "An upright (axis world z) cylinder, centre at half height.")
      .def(py::init<const Eigen::Vector3d&, double, double, double, double>(), "centre"_a,
           "radius"_a, "height"_a, "scale"_a = 0.1, "smoothing"_a = 0.005)
      .def_property_readonly("centre", &CylinderPotential::centre)
      .def_property_readonly("radius", &CylinderPotential::radius)
      .def_property_readonly("height", &CylinderPotential::height);
  py::class_<BoxPotential, ShapePotential, py::smart_holder>(
      m, "BoxPotential", "A box of edge lengths size, axes the columns of world_R_box.")
      .def(py::init<const Eigen::Vector3d&, const Eigen::Vector3d&, const Eigen::Matrix3d&, double,
                    double>(),
           "centre"_a, "size"_a, "world_R_box"_a = Eigen::Matrix3d::Identity(), "scale"_a = 0.1,
           "smoothing"_a = 0.005)
      .def_property_readonly("centre", &BoxPotential::centre)
      .def_property_readonly("size", &BoxPotential::size)
      .def_property_readonly("rotation", &BoxPotential::rotation);
}
