#include "gpis/kernel.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {
namespace {

constexpr double kSqrt5 = 2.23606797749978969640917366873128;
// Below this distance the singular radial functions (thin plate g2, g3; Matern g3) are replaced by
// their vanishing products with powers of d: the terms they multiply are O(r) or smaller there.
constexpr double kTinyDistance = 1e-150;
// Eigen's vectorised exp clamps its argument here: below it, it returns about 5.6e-309 instead of
// underflowing to 0, which the powers of d multiplying the derivatives then blow up far away.
constexpr double kVectorExpMin = -709.784;
// The thin plate's polynomial grows as r^3: within this many radii (r / R)^3 stays below 1e150.
constexpr double kThinPlateMaxRadii = 1e49;

}  // namespace

Kernel::Kernel(Type type, double length_scale, double variance)
    : type_(type), length_scale_(length_scale), variance_(variance) {
  if (!(length_scale > 0.0) || !std::isfinite(length_scale)) {
    throw std::invalid_argument("length_scale must be positive and finite, got " +
                                std::to_string(length_scale));
  }
  if (!(variance > 0.0) || !std::isfinite(variance)) {
    throw std::invalid_argument("variance must be positive and finite, got " +
                                std::to_string(variance));
  }
}

std::string Kernel::name() const {
  switch (type_) {
    case Type::SquaredExponential:
      return "SquaredExponential";
    case Type::ThinPlate:
      return "ThinPlate";
    case Type::Matern52:
      return "Matern52";
  }
  return "Kernel";
}

double Kernel::max_coordinate() const {
  if (type_ == Type::ThinPlate) return kThinPlateMaxRadii * length_scale_;
  return std::numeric_limits<double>::infinity();
}

double Kernel::far_squared_distance() const {
  switch (type_) {
    case Type::SquaredExponential:
      return 1.001 * (-2.0 * kVectorExpMin) * length_scale_ * length_scale_;
    case Type::Matern52: {
      const double r = -kVectorExpMin * length_scale_ / kSqrt5;
      return 1.001 * r * r;
    }
    case Type::ThinPlate:
      break;
  }
  return std::numeric_limits<double>::infinity();
}

Kernel Kernel::with_parameters(double length_scale, double variance) const {
  return Kernel(type_, length_scale, variance);
}

Radial Kernel::radial(double r2) const {
  const double s2 = variance_;
  const double l = length_scale_;
  switch (type_) {
    case Type::SquaredExponential: {
      const double il2 = 1.0 / (l * l);
      const double g0 = s2 * std::exp(-0.5 * r2 * il2);
      return {g0, -g0 * il2, g0 * il2 * il2, -g0 * il2 * il2 * il2};
    }
    case Type::ThinPlate: {
      const double r = std::sqrt(r2);
      const double iR = 1.0 / l;
      const double iR2 = iR * iR;
      const double iR3 = iR2 * iR;
      const double g0 = s2 * (2.0 * r2 * r * iR3 - 3.0 * r2 * iR2 + 1.0);
      const double g1 = 6.0 * s2 * (r * iR3 - iR2);
      if (r < kTinyDistance) return {g0, g1, 0.0, 0.0};
      return {g0, g1, 6.0 * s2 * iR3 / r, -6.0 * s2 * iR3 / (r2 * r)};
    }
    case Type::Matern52: {
      const double r = std::sqrt(r2);
      const double a = kSqrt5 / l;
      const double e = std::exp(-a * r);
      // Far enough for exp to underflow the polynomial may overflow (inf * 0): the products are
      // the zeros (with their signs) that finite polynomials give.
      if (e == 0.0) return {0.0, -0.0, 0.0, -0.0};
      const double a2 = a * a;
      const double g0 = s2 * (1.0 + a * r + a2 * r2 / 3.0) * e;
      const double g1 = -s2 * a2 / 3.0 * (1.0 + a * r) * e;
      const double g2 = s2 * a2 * a2 / 3.0 * e;
      const double g3 = r < kTinyDistance ? 0.0 : -s2 * a2 * a2 * a / (3.0 * r) * e;
      return {g0, g1, g2, g3};
    }
  }
  return {0, 0, 0, 0};
}

namespace {

// The squared exponential's phi at n squared distances: s2 exp(-r2 / (2 l^2)), 0 where the
// vectorised exp underflows.
void squared_exponential_value(const double* r2_ptr, Eigen::Index n, double s2, double l,
                               double* g0_ptr) {
  const Eigen::Map<const Eigen::ArrayXd> r2(r2_ptr, n);
  Eigen::Map<Eigen::ArrayXd> g0(g0_ptr, n);
  const double il2 = 1.0 / (l * l);
  g0 = s2 * (-0.5 * il2 * r2).exp();
  // Far away (a separate pass: the vectorised exp above must stay as it is) exp underflows.
  if (r2.maxCoeff() > 0.999 * (-2.0 * kVectorExpMin) * l * l) {
    for (Eigen::Index i = 0; i < n; ++i) {
      if (-0.5 * il2 * r2[i] < kVectorExpMin) g0[i] = 0.0;
    }
  }
}

}  // namespace

void Kernel::radial_value(const double* r2, Eigen::Index n, double* g0, double* g1,
                          double* g2) const {
  if (type_ == Type::SquaredExponential) {
    squared_exponential_value(r2, n, variance_, length_scale_, g0);
  } else {
    radial(r2, n, g0, g1, g2, nullptr);
  }
}

void Kernel::radial(const double* r2_ptr, Eigen::Index n, double* g0_ptr, double* g1_ptr,
                    double* g2_ptr, double* g3_ptr) const {
  using Eigen::ArrayXd;
  using Map = Eigen::Map<ArrayXd>;
  const Eigen::Map<const ArrayXd> r2(r2_ptr, n);
  Map g0(g0_ptr, n), g1(g1_ptr, n), g2(g2_ptr, n);
  const double s2 = variance_;
  const double l = length_scale_;
  switch (type_) {
    case Type::SquaredExponential: {
      const double il2 = 1.0 / (l * l);
      squared_exponential_value(r2_ptr, n, s2, l, g0_ptr);
      g1 = -il2 * g0;
      g2 = (il2 * il2) * g0;
      if (g3_ptr) Map(g3_ptr, n) = -(il2 * il2 * il2) * g0;
      return;
    }
    case Type::ThinPlate: {
      const double iR = 1.0 / l;
      const double iR2 = iR * iR;
      const double iR3 = iR2 * iR;
      // g1 doubles as scratch for r before it gets its own value.
      g1 = r2.sqrt();
      g0 = s2 * (2.0 * iR3 * r2 * g1 - 3.0 * iR2 * r2 + 1.0);
      g2 = (g1 < kTinyDistance).select(0.0, (6.0 * s2 * iR3) / g1);
      if (g3_ptr) {
        Map(g3_ptr, n) = (g1 < kTinyDistance).select(0.0, (-6.0 * s2 * iR3) / (r2 * g1));
      }
      g1 = 6.0 * s2 * (iR3 * g1 - iR2);
      return;
    }
    case Type::Matern52: {
      const double a = kSqrt5 / l;
      const double a2 = a * a;
      g1 = r2.sqrt();  // r, as scratch
      g2 = (-a * g1).exp();
      g0 = s2 * (1.0 + a * g1 + (a2 / 3.0) * r2) * g2;
      if (g3_ptr) {
        Map(g3_ptr, n) = (g1 < kTinyDistance).select(0.0, (-s2 * a2 * a2 * a / 3.0) * g2 / g1);
      }
      g1 = (-s2 * a2 / 3.0) * (1.0 + a * g1) * g2;
      g2 = (s2 * a2 * a2 / 3.0) * g2;
      // Far away exp underflows (and the polynomial may overflow): the radial functions are 0.
      if (r2.maxCoeff() > 0.999 * (kVectorExpMin / a) * (kVectorExpMin / a)) {
        for (Eigen::Index i = 0; i < n; ++i) {
          if (-a * std::sqrt(r2[i]) < kVectorExpMin) {
            g0[i] = g1[i] = g2[i] = 0.0;
            if (g3_ptr) g3_ptr[i] = 0.0;
          }
        }
      }
      return;
    }
  }
}

Radial Kernel::radial_dlog_length_scale(double r2) const {
  const double s2 = variance_;
  const double l = length_scale_;
  switch (type_) {
    case Type::SquaredExponential: {
      const double il2 = 1.0 / (l * l);
      const double phi = s2 * std::exp(-0.5 * r2 * il2);
      // Where exp underflows the powers of r may overflow (inf * 0): those products are 0.
      if (phi == 0.0) return {0.0, -0.0, 0.0, 0.0};
      return {phi * r2 * il2, phi * (2.0 * il2 - r2 * il2 * il2),
              phi * (-4.0 * il2 * il2 + r2 * il2 * il2 * il2), 0.0};
    }
    case Type::ThinPlate: {
      const double r = std::sqrt(r2);
      const double iR = 1.0 / l;
      const double iR2 = iR * iR;
      const double iR3 = iR2 * iR;
      const double h0 = -6.0 * s2 * (r2 * r * iR3 - r2 * iR2);
      const double h1 = -(18.0 * s2 * r * iR3 - 12.0 * s2 * iR2);
      const double h2 = r < kTinyDistance ? 0.0 : -18.0 * s2 * iR3 / r;
      return {h0, h1, h2, 0.0};
    }
    case Type::Matern52: {
      const double r = std::sqrt(r2);
      const double a = kSqrt5 / l;
      const double a2 = a * a;
      const double e = std::exp(-a * r);
      if (e == 0.0) return {0.0, -0.0, 0.0, 0.0};  // as for the squared exponential
      return {s2 * a2 * r2 / 3.0 * (1.0 + a * r) * e,
              s2 * a2 / 3.0 * e * (2.0 * (1.0 + a * r) - a2 * r2),
              -s2 * a2 * a2 / 3.0 * e * (4.0 - a * r), 0.0};
    }
  }
  return {0, 0, 0, 0};
}

void covariance_block(const Radial& g, const double* d, int dim, bool grad_i, bool grad_j,
                      double* out, Eigen::Index ld) {
  // R&W (2006) eq. 9.1-9.2 style: cov(f_i, f_j) = phi, cov(f_i, d_b f_j) = -d_b phi(d),
  // cov(d_a f_i, f_j) = d_a phi(d), cov(d_a f_i, d_b f_j) = -d_a d_b phi(d), with d = x_i - x_j.
  auto at = [&](int r, int c) -> double& { return out[r + c * ld]; };
  at(0, 0) = g.g0;
  if (grad_j) {
    for (int b = 0; b < dim; ++b) at(0, 1 + b) = -g.g1 * d[b];
  }
  if (grad_i) {
    for (int a = 0; a < dim; ++a) at(1 + a, 0) = g.g1 * d[a];
  }
  if (grad_i && grad_j) {
    for (int a = 0; a < dim; ++a) {
      for (int b = 0; b < dim; ++b) {
        at(1 + a, 1 + b) = -((a == b ? g.g1 : 0.0) + g.g2 * d[a] * d[b]);
      }
    }
  }
}

RowMatrixXd Kernel::covariance(const PointsRef& a, const PointsRef& b) const {
  if (a.cols() != b.cols()) {
    throw std::invalid_argument("a has " + std::to_string(a.cols()) + " columns, b has " +
                                std::to_string(b.cols()));
  }
  check_points(a, static_cast<int>(a.cols()), "a");
  check_points(b, static_cast<int>(b.cols()), "b");
  RowMatrixXd K(a.rows(), b.rows());
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    for (Eigen::Index j = 0; j < b.rows(); ++j) {
      K(i, j) = radial((a.row(i) - b.row(j)).squaredNorm()).g0;
    }
  }
  return K;
}

Eigen::MatrixXd Kernel::joint_covariance(const PointsRef& points, bool gradients) const {
  const int dim = static_cast<int>(points.cols());
  check_points(points, dim, "points");
  const Eigen::Index n = points.rows();
  const int per = gradients ? 1 + dim : 1;
  Eigen::MatrixXd K(n * per, n * per);
  Eigen::VectorXd d(dim);
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = 0; i < n; ++i) {
      d = (points.row(i) - points.row(j)).transpose();
      covariance_block(radial(d.squaredNorm()), d.data(), dim, gradients, gradients,
                       &K(i * per, j * per), K.rows());
    }
  }
  return K;
}

}  // namespace gpis_grasp::gpis
