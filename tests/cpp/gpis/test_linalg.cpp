// The BLAS/LAPACK wrappers against Eigen's dense reference on the same matrices, on blocks of a
// larger storage (leading dimension above the row count), with one and several right-hand sides.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "gpis/linalg.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::gpis::linalg {
namespace {

using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

/// A symmetric positive definite n x n matrix with condition number about 10.
Eigen::MatrixXd spd(std::mt19937_64& gen, int n) {
  const Eigen::MatrixXd A = uniform(gen, n, n, -1.0, 1.0);
  return A * A.transpose() / n + Eigen::MatrixXd::Identity(n, n);
}

/// An n x n matrix stored in the top-left corner of a (n + 3) x (n + 3) buffer filled with 7s,
/// so that a wrapper reading or writing outside its block shows.
Eigen::MatrixXd embedded(const Eigen::MatrixXd& A) {
  Eigen::MatrixXd S = Eigen::MatrixXd::Constant(A.rows() + 3, A.cols() + 3, 7.0);
  S.topLeftCorner(A.rows(), A.cols()) = A;
  return S;
}

// Rounding of O(n) products of O(1) numbers at n = 9: 1e-12 is ample.
constexpr double kTol = 1e-12;

TEST(Linalg, CholeskyLowerEqualsEigensLltAndLeavesTheRestAlone) {
  auto gen = seeded_rng();
  const Eigen::MatrixXd A = spd(gen, 9);
  Eigen::MatrixXd S = embedded(A);
  ASSERT_EQ(cholesky_lower(block_of(S, 9, 9)), 0);
  const Eigen::MatrixXd L = S.topLeftCorner(9, 9).triangularView<Eigen::Lower>();
  const Eigen::MatrixXd L_ref = A.llt().matrixL();
  EXPECT_TRUE(matrices_near(L, L_ref, kTol));
  EXPECT_TRUE(matrices_near(S.bottomRows(3), Eigen::MatrixXd::Constant(3, 12, 7.0), 0.0));
  // The strict upper triangle is not written.
  EXPECT_EQ(S(0, 8), A(0, 8));
}

TEST(Linalg, CholeskyReportsTheFirstNonPositiveMinor) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Identity(4, 4);
  A(2, 2) = -1.0;
  EXPECT_EQ(cholesky_lower(block_of(A, 4, 4)), 3);
  Eigen::MatrixXd empty(0, 0);
  EXPECT_EQ(cholesky_lower(block_of(empty, 0, 0)), 0);
}

TEST(Linalg, TriangularSolvesEqualDenseSolves) {
  auto gen = seeded_rng();
  const Eigen::MatrixXd A = spd(gen, 9);
  Eigen::MatrixXd S = embedded(A);
  ASSERT_EQ(cholesky_lower(block_of(S, 9, 9)), 0);
  const Eigen::MatrixXd L = S.topLeftCorner(9, 9).triangularView<Eigen::Lower>();
  const Block Lb = block_of(S, 9, 9);
  for (int cols : {1, 4}) {  // dtrsv and dtrsm
    for (bool transpose : {false, true}) {
      const Eigen::MatrixXd B = uniform(gen, 9, cols, -1.0, 1.0);
      Eigen::MatrixXd X = embedded(B);
      solve_lower(Lb, block_of(X, 9, cols), transpose);
      const Eigen::MatrixXd ref = transpose ? Eigen::MatrixXd(L.transpose().lu().solve(B))
                                            : Eigen::MatrixXd(L.lu().solve(B));
      EXPECT_TRUE(matrices_near(X.topLeftCorner(9, cols), ref, kTol))
          << cols << " columns, transpose " << transpose;
      EXPECT_EQ(X(9, 0), 7.0);
    }
  }
  // B L^-T for a few rows (the incremental update's L21).
  const Eigen::MatrixXd B = uniform(gen, 3, 9, -1.0, 1.0);
  Eigen::MatrixXd X = embedded(B);
  solve_lower_right_transpose(Lb, block_of(X, 3, 9));
  const Eigen::MatrixXd ref = L.lu().solve(B.transpose()).transpose();
  EXPECT_TRUE(matrices_near(X.topLeftCorner(3, 9), ref, kTol));
  EXPECT_EQ(X(3, 0), 7.0);
}

TEST(Linalg, RankUpdatesEqualDenseProducts) {
  auto gen = seeded_rng();
  const Eigen::MatrixXd A = uniform(gen, 5, 4, -1.0, 1.0);
  const Eigen::MatrixXd B = uniform(gen, 4, 6, -1.0, 1.0);
  const Eigen::MatrixXd C0 = uniform(gen, 5, 5, -1.0, 1.0);
  Eigen::MatrixXd Ab = embedded(A), Bb = embedded(B), C = embedded(C0);
  subtract_aat_lower(block_of(Ab, 5, 4), block_of(C, 5, 5));
  const Eigen::MatrixXd lower = C.topLeftCorner(5, 5).triangularView<Eigen::Lower>();
  const Eigen::MatrixXd lower_ref = (C0 - A * A.transpose()).triangularView<Eigen::Lower>();
  EXPECT_TRUE(matrices_near(lower, lower_ref, kTol));
  EXPECT_EQ(C(0, 4), C0(0, 4));  // the upper triangle is not written
  const Eigen::MatrixXd D0 = uniform(gen, 5, 6, -1.0, 1.0);
  Eigen::MatrixXd D = embedded(D0);
  subtract_ab(block_of(Ab, 5, 4), block_of(Bb, 4, 6), block_of(D, 5, 6));
  EXPECT_TRUE(matrices_near(D.topLeftCorner(5, 6), D0 - A * B, kTol));
  EXPECT_EQ(D(5, 0), 7.0);
}

TEST(Linalg, InverseFromCholeskyIsTheInverse) {
  auto gen = seeded_rng();
  const Eigen::MatrixXd A = spd(gen, 7);
  Eigen::MatrixXd S = embedded(A);
  ASSERT_EQ(cholesky_lower(block_of(S, 7, 7)), 0);
  ASSERT_EQ(inverse_from_cholesky(block_of(S, 7, 7)), 0);
  const Eigen::MatrixXd lower = S.topLeftCorner(7, 7).triangularView<Eigen::Lower>();
  const Eigen::MatrixXd lower_ref = Eigen::MatrixXd(A.inverse()).triangularView<Eigen::Lower>();
  EXPECT_TRUE(matrices_near(lower, lower_ref, 1e-11));
}

}  // namespace
}  // namespace gpis_grasp::gpis::linalg
