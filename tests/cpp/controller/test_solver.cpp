// The per-step solve against the stacked weighted least-squares solution and the original's
// closed form; the clamps.
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "controller/solver.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::controller {
namespace {

using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

std::vector<TaskVariable> random_tasks(std::mt19937_64& gen, int n) {
  std::vector<TaskVariable> tasks;
  for (int dim : {3, 1, 6, 2}) {
    TaskVariable t;
    t.name = "task" + std::to_string(tasks.size());
    t.y = uniform(gen, dim, 1, -1, 1);
    t.y_target = uniform(gen, dim, 1, -1, 1);
    t.rho = uniform(gen, dim, 1, 0, 100);
    t.J = uniform(gen, dim, n, -1, 1);
    tasks.push_back(t);
  }
  tasks[2].rho[1] = 0.0;  // a switched-off row
  return tasks;
}

/// argmin |A delta - b|^2 with rows sqrt(rho) J | sqrt(rho) (y* - y), sqrt(W) I | 0,
/// sqrt(H) I | sqrt(H) delta_prev, solved by QR (no normal equations).
Eigen::VectorXd stacked_solution(const std::vector<TaskVariable>& tasks, const Eigen::VectorXd& W,
                                 const Eigen::VectorXd& H, const Eigen::VectorXd& delta_prev) {
  const int n = static_cast<int>(W.size());
  int rows = 0;
  for (const auto& t : tasks) rows += t.dim();
  rows += n + static_cast<int>(H.size());
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(rows, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(rows);
  int r = 0;
  for (const auto& t : tasks) {
    for (int i = 0; i < t.dim(); ++i, ++r) {
      A.row(r) = std::sqrt(t.rho[i]) * t.J.row(i);
      b[r] = std::sqrt(t.rho[i]) * (t.y_target[i] - t.y[i]);
    }
  }
  for (int j = 0; j < n; ++j, ++r) A(r, j) = std::sqrt(W[j]);
  for (int j = 0; j < H.size(); ++j, ++r) {
    A(r, j) = std::sqrt(H[j]);
    b[r] = std::sqrt(H[j]) * delta_prev[j];
  }
  return A.colPivHouseholderQr().solve(b);
}

}  // namespace

TEST(StepSolver, KinematicStepEqualsStackedWeightedLeastSquares) {
  const int n = 14;
  auto gen = seeded_rng();
  const auto tasks = random_tasks(gen, n);
  const Eigen::VectorXd W = uniform(gen, n, 1, 0.05, 1.0);
  StepSolver solver(n);
  Eigen::VectorXd delta(n);
  solver.solve(tasks, W, Eigen::VectorXd(), Eigen::VectorXd(), delta);
  // Both are backward stable; the system's condition number is ~1e4 here, so 1e-10 is ample.
  EXPECT_TRUE(matrices_near(delta, stacked_solution(tasks, W, Eigen::VectorXd(), Eigen::VectorXd()), 1e-10));
}

TEST(StepSolver, DynamicStepEqualsStackedWeightedLeastSquares) {
  const int n = 14;
  auto gen = seeded_rng();
  const auto tasks = random_tasks(gen, n);
  const Eigen::VectorXd W = uniform(gen, n, 1, 0.05, 1.0);
  const Eigen::VectorXd H = uniform(gen, n, 1, 0.0, 5.0);
  const Eigen::VectorXd prev = uniform(gen, n, 1, -0.01, 0.01);
  StepSolver solver(n);
  Eigen::VectorXd delta(n);
  solver.solve(tasks, W, H, prev, delta);
  EXPECT_TRUE(matrices_near(delta, stacked_solution(tasks, W, H, prev), 1e-10));
}

TEST(StepSolver, KinematicStepEqualsTheOriginalsClosedForm) {
  const int n = 14;
  auto gen = seeded_rng();
  const auto tasks = random_tasks(gen, n);
  const Eigen::VectorXd W = uniform(gen, n, 1, 0.05, 1.0);
  const Eigen::VectorXd q = uniform(gen, n, 1, -1, 1);
  // q_next = (W + sum rho J^T J)^-1 (W q + sum rho J^T (y* - y + J q)), written out densely.
  Eigen::MatrixXd A = W.asDiagonal();
  Eigen::VectorXd b = W.asDiagonal() * q;
  for (const auto& t : tasks) {
    const Eigen::MatrixXd J = t.J;
    A += J.transpose() * t.rho.asDiagonal() * J;
    b += J.transpose() * t.rho.asDiagonal() * (t.y_target - t.y + J * q);
  }
  const Eigen::VectorXd q_next = A.ldlt().solve(b);
  StepSolver solver(n);
  Eigen::VectorXd delta(n);
  solver.solve(tasks, W, Eigen::VectorXd(), Eigen::VectorXd(), delta);
  EXPECT_TRUE(matrices_near(q + delta, q_next, 1e-10));
}

TEST(StepSolver, ClampKeepsTheDirectionAndTheBounds) {
  Eigen::VectorXd d(4);
  d << 0.02, -0.005, 0.001, 0.0;
  const Eigen::VectorXd before = d;
  EXPECT_DOUBLE_EQ(StepSolver::clamp_step(d, 0.01), 0.5);
  EXPECT_TRUE(matrices_near(d, 0.5 * before, 1e-15));
  EXPECT_DOUBLE_EQ(StepSolver::clamp_step(d, 0.01), 1.0);  // already within
  Eigen::VectorXd q(3), lo(3), hi(3);
  q << -2.0, 0.5, 3.0;
  lo << -1.0, -1.0, -1.0;
  hi << 1.0, 1.0, 1.0;
  StepSolver::clamp_to_limits(q, lo, hi);
  EXPECT_TRUE(matrices_near(q, Eigen::Vector3d(-1.0, 0.5, 1.0), 0.0));
}

TEST(StepSolver, WrongSizesThrow) {
  StepSolver solver(14);
  Eigen::VectorXd delta(14);
  auto gen = seeded_rng();
  auto tasks = random_tasks(gen, 13);
  EXPECT_THROW(solver.solve(tasks, Eigen::VectorXd::Ones(14), Eigen::VectorXd(), Eigen::VectorXd(), delta),
               std::invalid_argument);
  EXPECT_THROW(solver.solve({}, Eigen::VectorXd::Ones(13), Eigen::VectorXd(), Eigen::VectorXd(), delta),
               std::invalid_argument);
  EXPECT_THROW(StepSolver(0), std::invalid_argument);
}

}  // namespace gpis_grasp::controller
