#include "gpis/observations.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {
namespace {

using Eigen::Index;

std::string shape(Index r, Index c) {
  return "(" + std::to_string(r) + ", " + std::to_string(c) + ")";
}

void check_finite_nonnegative(const Eigen::Ref<const RowMatrixXd>& x, const char* name) {
  if (!x.allFinite()) throw std::invalid_argument(std::string(name) + " holds NaN or inf");
  if ((x.array() < 0.0).any()) {
    throw std::invalid_argument(std::string(name) + " holds a negative variance");
  }
}

std::string readable(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

void check_magnitude(const Eigen::Ref<const RowMatrixXd>& x, const char* name) {
  if (x.size() > 0 && !(x.cwiseAbs().maxCoeff() <= kMaxMagnitude)) {
    throw std::invalid_argument(std::string(name) + " holds a magnitude above 1e150 (largest " +
                                readable(x.cwiseAbs().maxCoeff()) +
                                "): the GP's squared distances and weights would overflow");
  }
}

}  // namespace

void check_observation_points(const PointsRef& points, int dim) {
  const Index d = points.cols();
  if (d < 1 || d > 3) {
    throw std::invalid_argument("points has " + std::to_string(d) +
                                " columns: expected points (N, d) with d in {1, 2, 3}");
  }
  if (dim != 0 && d != dim) {
    throw std::invalid_argument("points has dimension " + std::to_string(d) +
                                ", but this GPIS holds points of dimension " + std::to_string(dim));
  }
  check_points(points, static_cast<int>(d), "points");
  check_magnitude(points, "points");
}

Observations make_observations(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
                               const std::optional<Eigen::VectorXd>& values,
                               const Eigen::VectorXd& value_noise,
                               const RowMatrixXd& gradient_noise) {
  const Index k = points.rows();
  const Index d = points.cols();
  Observations o;
  o.points = points;
  o.normals.setZero(k, d);
  o.has_normal.setZero(k);
  if (normals) {
    if (normals->rows() != k || normals->cols() != d) {
      throw std::invalid_argument("normals has shape " + shape(normals->rows(), normals->cols()) +
                                  ", points has shape " + shape(k, d));
    }
    for (Index i = 0; i < k; ++i) {
      if (!normals->row(i).allFinite()) {
        throw std::invalid_argument("normals row " + std::to_string(i) + " holds NaN or inf");
      }
      const double len = normals->row(i).norm();
      if (!(len > 1e-12)) {
        throw std::invalid_argument("normals row " + std::to_string(i) +
                                    " has zero length: a normal needs a direction");
      }
      o.normals.row(i) = normals->row(i) / len;
    }
    o.has_normal.setOnes();
  }
  if (values) {
    if (values->size() != k) {
      throw std::invalid_argument("values has " + std::to_string(values->size()) +
                                  " entries, points has " + std::to_string(k) + " rows");
    }
    if (!values->allFinite()) throw std::invalid_argument("values holds NaN or inf");
    check_magnitude(values->transpose(), "values");
    o.values = *values;
  } else {
    o.values.setZero(k);
  }
  if (value_noise.size() != k) {
    throw std::invalid_argument("value_noise has " + std::to_string(value_noise.size()) +
                                " entries, points has " + std::to_string(k) + " rows");
  }
  check_finite_nonnegative(value_noise.transpose(), "value_noise");
  o.value_noise = value_noise;
  if (gradient_noise.rows() != k || gradient_noise.cols() != d) {
    throw std::invalid_argument("gradient_noise has shape " +
                                shape(gradient_noise.rows(), gradient_noise.cols()) +
                                ", expected " + shape(k, d));
  }
  check_finite_nonnegative(gradient_noise, "gradient_noise");
  o.gradient_noise = gradient_noise;
  o.input_noise.setZero(k);
  return o;
}

void check_point_covariance(const RowMatrixXd& S, Index k, Index d) {
  if (S.rows() != k || (S.cols() != d && S.cols() != d * d)) {
    throw std::invalid_argument("point_covariance has " + shape(S.rows(), S.cols()) +
                                " entries per point layout, expected (N, d) = " + shape(k, d) +
                                " or (N, d*d) = " + shape(k, d * d));
  }
  if (!S.allFinite()) throw std::invalid_argument("point_covariance holds NaN or inf");
}

Eigen::VectorXd input_noise_variance(const RowMatrixXd& S, const RowMatrixXd& g) {
  const Index k = g.rows();
  const Index d = g.cols();
  Eigen::VectorXd out(k);
  for (Index i = 0; i < k; ++i) {
    Eigen::MatrixXd Si = Eigen::MatrixXd::Zero(d, d);
    if (S.cols() == d) {
      Si.diagonal() = S.row(i).transpose();
    } else {
      for (Index a = 0; a < d; ++a)
        for (Index b = 0; b < d; ++b) Si(a, b) = S(i, a * d + b);
    }
    if ((Si - Si.transpose()).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + Si.cwiseAbs().maxCoeff()) ||
        (Si.diagonal().array() < 0.0).any()) {
      throw std::invalid_argument("point_covariance row " + std::to_string(i) +
                                  " is not a symmetric covariance with a non-negative diagonal");
    }
    if (S.cols() != d) {
      // A covariance is positive semi-definite: its smallest eigenvalue may be negative only by
      // rounding, relative to its largest.
      const Eigen::VectorXd eig =
          Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Si, Eigen::EigenvaluesOnly).eigenvalues();
      if (eig(0) < -1e-12 * std::max(1e-300, eig.cwiseAbs().maxCoeff())) {
        throw std::invalid_argument("point_covariance row " + std::to_string(i) +
                                    " is not positive semi-definite (smallest eigenvalue " +
                                    readable(eig(0)) + ")");
      }
    }
    const Eigen::VectorXd gi = g.row(i).transpose();
    out(i) = std::max(0.0, gi.dot(Si * gi));
  }
  return out;
}

void check_observations(const Observations& o, int dim) {
  const Index k = o.points.rows();
  const Index d = o.points.cols();
  if (d < 1 || d > 3 || (dim != 0 && d != dim)) {
    throw std::invalid_argument("observations have points of dimension " + std::to_string(d) +
                                (dim ? ", this GPIS holds dimension " + std::to_string(dim)
                                     : std::string(", expected 1, 2 or 3")));
  }
  check_points(o.points, static_cast<int>(d), "points");
  check_magnitude(o.points, "points");
  if (o.normals.rows() != k || o.normals.cols() != d || o.has_normal.size() != k ||
      o.values.size() != k || o.value_noise.size() != k || o.gradient_noise.rows() != k ||
      o.gradient_noise.cols() != d || o.input_noise.size() != k) {
    throw std::invalid_argument("observations: every field needs one row per point (" +
                                std::to_string(k) + ")");
  }
  if (!o.normals.allFinite() || !o.values.allFinite()) {
    throw std::invalid_argument("observations: normals or values hold NaN or inf");
  }
  check_magnitude(o.values.transpose(), "values");
  check_finite_nonnegative(o.value_noise.transpose(), "value_noise");
  check_finite_nonnegative(o.gradient_noise, "gradient_noise");
  check_finite_nonnegative(o.input_noise.transpose(), "input_noise");
  for (Index i = 0; i < k; ++i) {
    const double len = o.normals.row(i).norm();
    if (o.has_normal(i) ? std::abs(len - 1.0) > 1e-9 : len != 0.0) {
      throw std::invalid_argument(
          "observations: normals row " + std::to_string(i) +
          (o.has_normal(i) ? " is not a unit vector" : " must be zero without a normal"));
    }
  }
}

Observations concatenate(const Observations& a, const Observations& b) {
  if (a.points.rows() == 0) return b;
  Observations o;
  auto vcat_rows = [](const RowMatrixXd& x, const RowMatrixXd& y) {
    RowMatrixXd z(x.rows() + y.rows(), x.cols());
    z << x, y;
    return z;
  };
  auto vcat = [](const auto& x, const auto& y) {
    std::decay_t<decltype(x)> z(x.size() + y.size());
    z << x, y;
    return z;
  };
  o.points = vcat_rows(a.points, b.points);
  o.normals = vcat_rows(a.normals, b.normals);
  o.gradient_noise = vcat_rows(a.gradient_noise, b.gradient_noise);
  o.has_normal = vcat(a.has_normal, b.has_normal);
  o.values = vcat(a.values, b.values);
  o.value_noise = vcat(a.value_noise, b.value_noise);
  o.input_noise = vcat(a.input_noise, b.input_noise);
  return o;
}

}  // namespace gpis_grasp::gpis
