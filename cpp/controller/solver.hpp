#pragma once
/// @file The per-step operational-space solve of the paper's section III-B, in closed form.
///
/// With delta = q_next - q, the step minimises
///
///   sum_t sum_r rho_tr (y*_tr - y_tr - J_tr delta)^2 + delta^T W delta
///     + (delta - delta_prev)^T H (delta - delta_prev)
///
/// (W, H diagonal, H = 0 for the kinematic form). The normal equations
///   (W + H + sum rho J^T J) delta = sum rho J^T (y* - y) + H delta_prev
/// are solved by Cholesky (Eigen LLT) on preallocated matrices. The kinematic form is the original's
///   q_next = (W + sum rho J^T J)^-1 (W q + sum rho J^T (y* - y + J q)).
/// The dynamic form is the paper's acceleration penalty a^T H a with a = delta - delta_prev, the
/// change of the per-period joint step (rad per period, i.e. a dt^2 in rad/s^2 units).

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "controller/tasks.hpp"

namespace gpis_grasp::controller {

class StepSolver {
 public:
  /// For n joints; the matrices are allocated here, never in solve().
  explicit StepSolver(int n);

  /// Writes the minimiser delta (n,) of the cost above. W (n,) > 0; H (n,) >= 0 or empty
  /// (kinematic form, delta_prev then ignored); delta_prev (n,) or empty (= 0). Allocation-free.
  /// Throws std::invalid_argument on sizes, std::runtime_error when the system is not positive
  /// definite (W must be > 0).
  void solve(const std::vector<TaskVariable>& tasks, const Eigen::Ref<const Eigen::VectorXd>& W,
             const Eigen::Ref<const Eigen::VectorXd>& H,
             const Eigen::Ref<const Eigen::VectorXd>& delta_prev, Eigen::Ref<Eigen::VectorXd> delta);

  /// Scales delta uniformly so that max |delta_j| <= max_step (keeps its direction in task space).
  /// Returns the scale applied (1 when no clamp was needed).
  static double clamp_step(Eigen::Ref<Eigen::VectorXd> delta, double max_step);
  /// Clips q (n,) into [lower, upper] elementwise.
  static void clamp_to_limits(Eigen::Ref<Eigen::VectorXd> q, const Eigen::Ref<const Eigen::VectorXd>& lower,
                              const Eigen::Ref<const Eigen::VectorXd>& upper);

  /// The normal-equation matrix of the last solve (lower triangle valid), (n, n).
  const Eigen::MatrixXd& normal_matrix() const { return A_; }

 private:
  int n_;
  Eigen::MatrixXd A_;
  Eigen::VectorXd b_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

}  // namespace gpis_grasp::controller
