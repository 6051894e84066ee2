#include "gpis/shapes.hpp"

#include <Eigen/LU>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpis_grasp::gpis {

namespace {

void check_positive(double v, const char* name) {
  if (!std::isfinite(v) || !(v > 0.0)) {
    throw std::invalid_argument(std::string(name) + " must be finite and > 0, got " +
                                std::to_string(v));
  }
}

void check_finite(const Eigen::Vector3d& v, const char* name) {
  if (!v.allFinite()) throw std::invalid_argument(std::string(name) + " holds NaN or inf");
}

/// Smooth max by log-sum-exp over k terms t_j with gradients g_j (columns) and Hessians H_j:
/// d = (1/beta) log sum exp(beta t_j); grad = sum w_j g_j;
/// hess = sum w_j H_j + beta (sum w_j g_j g_j^T - grad grad^T), w the softmax weights.
/// Hessians of the terms are added by the caller (only the cylinder's radial term has one).
template <int K>
void smooth_max(const Eigen::Matrix<double, K, 1>& t, const Eigen::Matrix<double, 3, K>& g,
                double beta, double& d, Eigen::Vector3d& grad, Eigen::Matrix3d& hess,
                Eigen::Matrix<double, K, 1>& w) {
  const double m = t.maxCoeff();
  w = (beta * (t.array() - m)).exp().matrix();
  const double sum = w.sum();
  w /= sum;
  d = m + std::log(sum) / beta;
  grad = g * w;
  hess = beta * (g * w.asDiagonal() * g.transpose() - grad * grad.transpose());
}

}  // namespace

ProfileValues potential_profile(double u) {
  const double a = u + 1.0;
  const double e = std::exp(0.5 - 0.5 * a * a);
  // Far away exp underflows while a or a^2 may overflow (inf * 0): the zeros finite a gives.
  if (e == 0.0) return {1.0, std::copysign(0.0, a), std::copysign(0.0, 1.0 - a * a)};
  return {1.0 - e, a * e, e * (1.0 - a * a)};
}

ShapePotential::ShapePotential(double scale, double smoothing)
    : scale_(scale), smoothing_(smoothing) {
  check_positive(scale, "scale");
  check_positive(smoothing, "smoothing");
}

void ShapePotential::evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                                   double* hessian) const {
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
    double d;
    Eigen::Vector3d g;
    Eigen::Matrix3d h;
    distance(p, d, g, h);
    // phi(d / s): grad = phi' g / s, hess = phi'' g g^T / s^2 + phi' h / s.
    const ProfileValues pr = potential_profile(d / scale_);
    value[i] = pr.value;
    if (gradient) {
      Eigen::Map<Eigen::Vector3d>(gradient + 3 * i) = (pr.first / scale_) * g;
    }
    if (hessian) {
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(hessian + 9 * i) =
          (pr.second / (scale_ * scale_)) * g * g.transpose() + (pr.first / scale_) * h;
    }
  }
}

Eigen::VectorXd ShapePotential::distances(const PointsRef& points) const {
  check_points(points, 3, "points");
  Eigen::VectorXd out(points.rows());
  Eigen::Vector3d g;
  Eigen::Matrix3d h;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    distance(points.row(i).transpose(), out[i], g, h);
  }
  return out;
}

// ---- sphere ----

SpherePotential::SpherePotential(const Eigen::Vector3d& centre, double radius, double scale,
                                 double smoothing)
    : ShapePotential(scale, smoothing), centre_(centre), radius_(radius) {
  check_finite(centre, "centre");
  check_positive(radius, "radius");
  radius_eps_ = std::hypot(radius, smoothing);
}

void SpherePotential::distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                               Eigen::Matrix3d& hess) const {
  const Eigen::Vector3d v = world_x - centre_;
  const double r = std::sqrt(v.squaredNorm() + smoothing_ * smoothing_);
  d = r - radius_eps_;
  grad = v / r;
  hess = (Eigen::Matrix3d::Identity() - grad * grad.transpose()) / r;
}

// ---- cylinder ----

CylinderPotential::CylinderPotential(const Eigen::Vector3d& centre, double radius, double height,
                                     double scale, double smoothing)
    : ShapePotential(scale, smoothing), centre_(centre), radius_(radius), height_(height) {
  check_finite(centre, "centre");
  check_positive(radius, "radius");
  check_positive(height, "height");
  radius_eps_ = std::hypot(radius, smoothing);
}

void CylinderPotential::distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                                 Eigen::Matrix3d& hess) const {
  const Eigen::Vector3d p = world_x - centre_;
  const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y() + smoothing_ * smoothing_);
  if (std::isinf(rho)) {
    // Beyond ~1e154 off the axis rho overflows: infinitely far, where the profile is flat.
    d = rho;
    grad.setZero();
    hess.setZero();
    return;
  }
  const double half = 0.5 * height_;
  Eigen::Vector3d t(rho - radius_eps_, p.z() - half, -p.z() - half);
  Eigen::Matrix3d g;
  g.col(0) << p.x() / rho, p.y() / rho, 0.0;
  g.col(1) = Eigen::Vector3d::UnitZ();
  g.col(2) = -Eigen::Vector3d::UnitZ();
  Eigen::Vector3d w;
  smooth_max<3>(t, g, 1.0 / smoothing_, d, grad, hess, w);
  // Hessian of the radial term, (I_2 - u u^T) / rho on the xy block with u = (x, y) / rho.
  Eigen::Matrix3d h_radial = Eigen::Matrix3d::Zero();
  h_radial.topLeftCorner<2, 2>() =
      (Eigen::Matrix2d::Identity() - g.col(0).head<2>() * g.col(0).head<2>().transpose()) / rho;
  hess += w[0] * h_radial;
}

// ---- box ----

BoxPotential::BoxPotential(const Eigen::Vector3d& centre, const Eigen::Vector3d& size,
                           const Eigen::Matrix3d& world_R_box, double scale, double smoothing)
    : ShapePotential(scale, smoothing), centre_(centre), size_(size), world_R_box_(world_R_box) {
  check_finite(centre, "centre");
  check_positive(size.x(), "size[0]");
  check_positive(size.y(), "size[1]");
  check_positive(size.z(), "size[2]");
  if (!world_R_box.allFinite() ||
      !(world_R_box.transpose() * world_R_box).isApprox(Eigen::Matrix3d::Identity(), 1e-9) ||
      world_R_box.determinant() < 0.0) {
    throw std::invalid_argument("world_R_box must be a rotation matrix (orthonormal, det +1)");
  }
}

void BoxPotential::distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                            Eigen::Matrix3d& hess) const {
  const Eigen::Vector3d p = world_R_box_.transpose() * (world_x - centre_);
  const Eigen::Vector3d b = 0.5 * size_;
  Eigen::Matrix<double, 6, 1> t;
  Eigen::Matrix<double, 3, 6> g = Eigen::Matrix<double, 3, 6>::Zero();
  for (int k = 0; k < 3; ++k) {
    t[2 * k] = p[k] - b[k];
    t[2 * k + 1] = -p[k] - b[k];
    g(k, 2 * k) = 1.0;
    g(k, 2 * k + 1) = -1.0;
  }
  Eigen::Vector3d grad_box;
  Eigen::Matrix3d hess_box;
  Eigen::Matrix<double, 6, 1> w;
  smooth_max<6>(t, g, 1.0 / smoothing_, d, grad_box, hess_box, w);
  grad = world_R_box_ * grad_box;
  hess = world_R_box_ * hess_box * world_R_box_.transpose();
}

}  // namespace gpis_grasp::gpis
