#pragma once
/// @file The potential interface: anything that gives f, grad f and the Hessian of f at points.
///
/// The controller sees shapes only through this interface, so a GPIS posterior mean and an analytic
/// shape plug in alike. The convention is the paper's eq. (1): f = 0 on the surface, f < 0 inside,
/// f > 0 outside.

#include <memory>

#include "common/arrays.hpp"

namespace gpis_grasp::gpis {

/// Values and derivatives of a potential at N points of dimension d.
struct PotentialValues {
  Eigen::VectorXd value;  ///< f(x_i), shape (N,)
  RowMatrixXd gradient;   ///< grad f(x_i), shape (N, d); empty when not asked for
  RowMatrixXd hessian;    ///< Hessian of f at x_i, row-major d x d per row, shape (N, d*d); empty
                          ///< when not asked for
};

/// Interface of a scalar potential on R^d.
class Potential {
 public:
  virtual ~Potential() = default;

  /// Dimension d of the input space.
  virtual int dim() const = 0;

  /// Evaluates at the n points in `x` (row-major, n x d). Outputs are caller-owned, row-major
  /// buffers: `value` holds n doubles; `gradient` n*d or nullptr; `hessian` n*d*d or nullptr. Must
  /// not allocate for small n: the control loop calls it every step. Precondition: the inputs are
  /// finite (checked by the public `evaluate`).
  virtual void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                             double* hessian) const = 0;

  /// Checked, allocating convenience form of `evaluate_into` for points (N, dim()).
  PotentialValues evaluate(const PointsRef& x, bool gradient = true, bool hessian = false) const;
};

/// A constant potential f(x) = c: the paper's bias, the default prior mean of a GPIS.
class ConstantPotential final : public Potential {
 public:
  ConstantPotential(int dim, double value);
  int dim() const override { return dim_; }
  double constant() const { return value_; }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override;

 private:
  int dim_;
  double value_;
};

/// A potential moved rigidly by a translation: f(x) = inner(x - offset), with the inner
/// potential's gradient and Hessian. Lets a shape estimate kept in the frame it was perceived in
/// follow an object that was pushed (the offset is re-estimated from new sensor data) without
/// refitting it. The offset may be changed between evaluations (not concurrently with them).
class TranslatedPotential final : public Potential {
 public:
  /// Throws std::invalid_argument for a null inner potential or an offset that is not (dim,) and
  /// finite.
  TranslatedPotential(std::shared_ptr<const Potential> inner, const Eigen::VectorXd& offset);
  int dim() const override { return inner_->dim(); }
  const Eigen::VectorXd& offset() const { return offset_; }
  void set_offset(const Eigen::VectorXd& offset);
  const std::shared_ptr<const Potential>& inner() const { return inner_; }
  /// Allocation-free: shifts the points in fixed-size chunks on the stack.
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override;

 private:
  std::shared_ptr<const Potential> inner_;
  Eigen::VectorXd offset_;
};

/// Row-major dense data of x: x.data() when its rows are contiguous, else a copy kept in storage.
const double* dense_rows(const PointsRef& x, RowMatrixXd& storage);

/// Throws std::invalid_argument naming `name` when `x` is not (N, dim) or holds NaN or inf.
void check_points(const PointsRef& x, int dim, const char* name);

}  // namespace gpis_grasp::gpis
