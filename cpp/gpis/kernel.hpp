#pragma once
/// @file Stationary isotropic covariance functions with the derivatives a GP with gradient
/// observations needs.
///
/// Every kernel here is k(x, x') = phi(r), r = |d|, d = x - x', of the scale-family form
/// phi(r) = variance * psi(r / length_scale). Its derivatives in d are written with radial
/// functions g1 = phi'(r) / r, g2 = g1'(r) / r, g3 = g2'(r) / r:
///   d_a phi           = g1 d_a
///   d_a d_b phi       = g1 delta_ab + g2 d_a d_b
///   d_a d_b d_c phi   = g2 (delta_ab d_c + delta_ac d_b + delta_bc d_a) + g3 d_a d_b d_c
/// (R&W (2006) section 9.4 for derivative observations). For the squared exponential this gives the
/// paper's section II-C covariances, with sigma_w^4 (not sigma_w^2) below the second derivative.

#include <Eigen/Core>
#include <string>

#include "common/arrays.hpp"

namespace gpis_grasp::gpis {

/// Radial functions of a kernel at one distance (see the file comment for their meaning).
struct Radial {
  double g0;  ///< phi(r)
  double g1;  ///< phi'(r) / r
  double g2;  ///< g1'(r) / r
  double g3;  ///< g2'(r) / r
};

/// A stationary isotropic kernel, held by value: the three kinds share one representation so the
/// posterior's inner loops can dispatch once per block, not once per pair.
class Kernel {
 public:
  enum class Type { SquaredExponential, ThinPlate, Matern52 };

  /// Throws std::invalid_argument unless length_scale > 0 and variance > 0, both finite.
  Kernel(Type type, double length_scale, double variance);

  Type type() const { return type_; }
  /// sigma_w for the squared exponential, l for Matern 5/2, the radius R for the thin plate.
  double length_scale() const { return length_scale_; }
  /// k(x, x): the prior variance of f.
  double variance() const { return variance_; }
  std::string name() const;

  /// The largest coordinate magnitude of points and queries for which the posterior stays finite:
  /// unbounded for the squared exponential and Matern 5/2 (their far field underflows to 0),
  /// 1e49 R for the thin plate, whose polynomial grows as r^3.
  double max_coordinate() const;

  /// Beyond this squared distance the vectorised radial() gives exact zeros: infinite for the thin
  /// plate.
  double far_squared_distance() const;

  /// A copy with other hyperparameters.
  Kernel with_parameters(double length_scale, double variance) const;

  /// phi and its radial derivative functions at squared distance r2 >= 0 (unchecked: the caller
  /// holds finite distances). Where a g is singular at r = 0 but its product with the matching
  /// power of d vanishes there, it is returned as 0. Far away, where exp underflows, all are 0.
  Radial radial(double r2) const;

  /// Vectorised radial(): fills g0, g1, g2 (and g3 when not null) for n squared distances.
  void radial(const double* r2, Eigen::Index n, double* g0, double* g1, double* g2,
              double* g3) const;

  /// The vectorised radial()'s g0 alone, the same bits (g1 and g2: n doubles of scratch, which
  /// the kernels other than the squared exponential fill on the way).
  void radial_value(const double* r2, Eigen::Index n, double* g0, double* g1, double* g2) const;

  /// The derivatives of g0, g1, g2 with respect to log(length_scale), as radial functions of the
  /// same form: for a scale family, d/dlog(l) of an m-th derivative F of phi is -m F - d . grad F.
  Radial radial_dlog_length_scale(double r2) const;

  /// Prior covariance between two sets of points, values only: K[i, j] = k(a_i, b_j), shape (Na,
  /// Nb).
  RowMatrixXd covariance(const PointsRef& a, const PointsRef& b) const;

  /// Prior joint covariance of values and (when gradients) gradient components at the points,
  /// ordered per point as [f, df/dx_1, ..., df/dx_d]; shape (N (1+d), N (1+d)).
  Eigen::MatrixXd joint_covariance(const PointsRef& points, bool gradients) const;

 private:
  Type type_;
  double length_scale_;
  double variance_;
};

/// The paper's kernel: k = variance * exp(-r^2 / (2 length_scale^2)).
class SquaredExponential : public Kernel {
 public:
  explicit SquaredExponential(double length_scale, double variance = 1.0)
      : Kernel(Type::SquaredExponential, length_scale, variance) {}
};

/// Williams & Fitzgibbon's thin-plate kernel, k = variance (2 r^3 - 3 R r^2 + R^3) / R^3, a valid
/// covariance for points closer than R: choose R at least the diameter of the region of interest.
class ThinPlate : public Kernel {
 public:
  explicit ThinPlate(double radius, double variance = 1.0)
      : Kernel(Type::ThinPlate, radius, variance) {}
};

/// Matern 5/2: k = variance (1 + a r + a^2 r^2 / 3) exp(-a r), a = sqrt(5) / length_scale.
class Matern52 : public Kernel {
 public:
  explicit Matern52(double length_scale, double variance = 1.0)
      : Kernel(Type::Matern52, length_scale, variance) {}
};

/// Covariances between the unknowns of two observation sites at offset d = x_i - x_j (length dim):
/// fills block (rows: [f_i, grad f_i] when grad_i, cols: [f_j, grad f_j] when grad_j) from radial
/// functions `g` (kernel radial() or radial_dlog_length_scale()). `out` is column-major with
/// leading dimension ld.
void covariance_block(const Radial& g, const double* d, int dim, bool grad_i, bool grad_j,
                      double* out, Eigen::Index ld);

}  // namespace gpis_grasp::gpis
