#include "gpis/linalg.hpp"

#include <cstddef>
#include <vector>

// Fortran BLAS/LAPACK symbols, with the hidden character-length arguments of the gfortran ABI
// (harmless for BLAS implementations written in C).
extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info, std::size_t);
void dpotri_(const char* uplo, const int* n, double* a, const int* lda, int* info, std::size_t);
void dtrsm_(const char* side, const char* uplo, const char* transa, const char* diag, const int* m,
            const int* n, const double* alpha, const double* a, const int* lda, double* b,
            const int* ldb, std::size_t, std::size_t, std::size_t, std::size_t);
void dtrsv_(const char* uplo, const char* trans, const char* diag, const int* n, const double* a,
            const int* lda, double* x, const int* incx, std::size_t, std::size_t, std::size_t);
void dsyrk_(const char* uplo, const char* trans, const int* n, const int* k, const double* alpha,
            const double* a, const int* lda, const double* beta, double* c, const int* ldc,
            std::size_t, std::size_t);
void dgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
            const double* alpha, const double* a, const int* lda, const double* b, const int* ldb,
            const double* beta, double* c, const int* ldc, std::size_t, std::size_t);
}

namespace gpis_grasp::gpis::linalg {

int cholesky_lower(Block A) {
  int info = 0;
  if (A.rows == 0) return 0;
  dpotrf_("L", &A.rows, A.data, &A.ld, &info, 1);
  return info;
}

void solve_lower(const Block& L, Block B, bool transpose) {
  if (B.rows == 0 || B.cols == 0) return;
  if (B.cols == 1) {
    // One right-hand side: dtrsv streams L once, where dtrsm's blocking costs about twice that.
    const int inc = 1;
    dtrsv_("L", transpose ? "T" : "N", "N", &B.rows, L.data, &L.ld, B.data, &inc, 1, 1, 1);
    return;
  }
  const double one = 1.0;
  dtrsm_("L", "L", transpose ? "T" : "N", "N", &B.rows, &B.cols, &one, L.data, &L.ld, B.data, &B.ld,
         1, 1, 1, 1);
}

void solve_lower_right_transpose(const Block& L, Block B) {
  if (B.rows == 0 || B.cols == 0) return;
  // B L^-T = (L^-1 B^T)^T. For the few rows of an incremental update OpenBLAS's right-side dtrsm
  // is about three times slower than its left-side one on the transposed copy.
  std::vector<double> Bt(static_cast<std::size_t>(B.rows) * B.cols);
  for (int r = 0; r < B.rows; ++r)
    for (int c = 0; c < B.cols; ++c)
      Bt[c + static_cast<std::size_t>(r) * B.cols] = B.data[r + static_cast<std::size_t>(c) * B.ld];
  solve_lower(L, {Bt.data(), B.cols, B.rows, B.cols}, false);
  for (int r = 0; r < B.rows; ++r)
    for (int c = 0; c < B.cols; ++c)
      B.data[r + static_cast<std::size_t>(c) * B.ld] = Bt[c + static_cast<std::size_t>(r) * B.cols];
}

void subtract_aat_lower(const Block& A, Block C) {
  if (C.rows == 0 || A.cols == 0) return;
  const double minus_one = -1.0, one = 1.0;
  dsyrk_("L", "N", &C.rows, &A.cols, &minus_one, A.data, &A.ld, &one, C.data, &C.ld, 1, 1);
}

void subtract_ab(const Block& A, const Block& B, Block C) {
  if (C.rows == 0 || C.cols == 0 || A.cols == 0) return;
  const double minus_one = -1.0, one = 1.0;
  dgemm_("N", "N", &C.rows, &C.cols, &A.cols, &minus_one, A.data, &A.ld, B.data, &B.ld, &one,
         C.data, &C.ld, 1, 1);
}

int inverse_from_cholesky(Block L) {
  int info = 0;
  if (L.rows == 0) return 0;
  dpotri_("L", &L.rows, L.data, &L.ld, &info, 1);
  return info;
}

}  // namespace gpis_grasp::gpis::linalg
