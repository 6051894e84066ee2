#pragma once
/// @file The few dense LAPACK/BLAS calls the GP needs, on column-major Eigen storage.
///
/// Eigen's own LLT is single-threaded; the Cholesky factor and the triangular solves of the GP are
/// the O(n^3) and O(n^2 m) parts, so they go to the linked BLAS/LAPACK (OpenBLAS on Debian).

#include <Eigen/Core>

namespace gpis_grasp::gpis::linalg {

/// A column-major block: data pointer, size, and leading dimension of its storage.
struct Block {
  double* data;
  int rows;
  int cols;
  int ld;
};

/// In-place lower Cholesky factor of the symmetric positive definite n x n block A = L L^T (only
/// the lower triangle is read and written). Returns LAPACK's info: 0 on success, k > 0 when the
/// leading minor of order k is not positive definite.
int cholesky_lower(Block A);

/// B <- L^{-1} B (transpose false) or L^{-T} B (transpose true), L lower triangular n x n.
void solve_lower(const Block& L, Block B, bool transpose);

/// B <- B L^{-T}, L lower triangular n x n, B m x n.
void solve_lower_right_transpose(const Block& L, Block B);

/// C <- C - A A^T on the lower triangle (C n x n, A n x k).
void subtract_aat_lower(const Block& A, Block C);

/// C <- C - A B (C m x n, A m x k, B k x n).
void subtract_ab(const Block& A, const Block& B, Block C);

/// In-place inverse of A from its lower Cholesky factor (lower triangle written). Returns info.
int inverse_from_cholesky(Block L);

/// A Block view of an Eigen column-major matrix's top-left corner.
inline Block block_of(Eigen::MatrixXd& M, int rows, int cols) {
  return {M.data(), rows, cols, static_cast<int>(M.rows())};
}

}  // namespace gpis_grasp::gpis::linalg
