#include "controller/solver.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpis_grasp::controller {

StepSolver::StepSolver(int n) : n_(n), A_(n, n), b_(n), llt_(n) {
  if (n < 1) throw std::invalid_argument("n must be at least 1, got " + std::to_string(n));
}

void StepSolver::solve(const std::vector<TaskVariable>& tasks,
                       const Eigen::Ref<const Eigen::VectorXd>& W,
                       const Eigen::Ref<const Eigen::VectorXd>& H,
                       const Eigen::Ref<const Eigen::VectorXd>& delta_prev,
                       Eigen::Ref<Eigen::VectorXd> delta) {
  if (W.size() != n_ || delta.size() != n_ || (H.size() != 0 && H.size() != n_) ||
      (delta_prev.size() != 0 && delta_prev.size() != n_)) {
    throw std::invalid_argument("W, delta (and H, delta_prev when given) must have " +
                                std::to_string(n_) + " entries");
  }
  A_.setZero();
  A_.diagonal() = W;
  b_.setZero();
  if (H.size() == n_) {
    A_.diagonal() += H;
    if (delta_prev.size() == n_) b_.array() += H.array() * delta_prev.array();
  }
  auto lower = A_.selfadjointView<Eigen::Lower>();
  for (const TaskVariable& t : tasks) {
    if (t.J.cols() != n_) {
      throw std::invalid_argument("task '" + t.name + "' has a Jacobian with " +
                                  std::to_string(t.J.cols()) + " columns, expected " +
                                  std::to_string(n_));
    }
    for (Eigen::Index r = 0; r < t.J.rows(); ++r) {
      const double rho = t.rho[r];
      if (rho == 0.0) continue;
      lower.rankUpdate(t.J.row(r).transpose(), rho);
      b_.noalias() += (rho * (t.y_target[r] - t.y[r])) * t.J.row(r).transpose();
    }
  }
  llt_.compute(A_);
  if (llt_.info() != Eigen::Success) {
    throw std::runtime_error("the step's normal matrix is not positive definite (is W > 0?)");
  }
  delta = b_;
  llt_.solveInPlace(delta);
}

double StepSolver::clamp_step(Eigen::Ref<Eigen::VectorXd> delta, double max_step) {
  const double m = delta.cwiseAbs().maxCoeff();
  if (!(m > max_step)) return 1.0;
  const double scale = max_step / m;
  delta *= scale;
  return scale;
}

void StepSolver::clamp_to_limits(Eigen::Ref<Eigen::VectorXd> q,
                                 const Eigen::Ref<const Eigen::VectorXd>& lower,
                                 const Eigen::Ref<const Eigen::VectorXd>& upper) {
  q = q.cwiseMax(lower).cwiseMin(upper);
}

}  // namespace gpis_grasp::controller
