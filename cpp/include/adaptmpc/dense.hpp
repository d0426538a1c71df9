// Small dense kernels for the sizes of the core (tens of rows), where plain
// column- or row-oriented loops beat Eigen's dynamic-size kernels. The core
// has exactly one Cholesky factorisation, cholesky_lower(); every solver
// factors through it.
#pragma once

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// x[0:len] -= sum_k s[k * s_stride] * y[k * y_stride + (0:len)] for
// k = 0, 1, ..., count - 1 in that order: every entry one chain of
// multiply-subtracts in k order, kept in registers for the whole chain. The
// inner step of the factorisation and the substitutions below.
void subtract_chain(double* x, Eigen::Index len, const double* y, Eigen::Index y_stride, const double* s,
                    Eigen::Index s_stride, Eigen::Index count);

// C (m x n, column-major, leading dimension ldc) = alpha A B (or += with
// accumulate) for a column-major A (m x K, leading dimension lda) and
// B(k, j) = b[k * bk + j * bj]. Each entry is one chain of multiply-adds in k
// order, scaled by alpha at the end, whichever register block it falls in.
// For the small products of the backward passes.
void small_product(Eigen::Index m, Eigen::Index n, Eigen::Index K, double alpha, const double* a,
                   Eigen::Index lda, const double* b, Eigen::Index bk, Eigen::Index bj, bool accumulate,
                   double* c, Eigen::Index ldc);

// The upper triangle of a square C = alpha A B (n x n), or += with
// accumulate, arguments as for small_product(); entries below the diagonal
// may be written too, with the values small_product() would give them. For
// the symmetric products of the backward passes (Q = F^T Vxx' F, Qxu K).
void small_product_upper(Eigen::Index n, Eigen::Index K, double alpha, const double* a, Eigen::Index lda,
                         const double* b, Eigen::Index bk, Eigen::Index bj, bool accumulate, double* c,
                         Eigen::Index ldc);

// Copies the lower triangle of a square matrix onto the upper one.
void mirror_lower(Eigen::Ref<Mat> A);

// Copies the upper triangle of the leading n x n block of a column-major
// matrix (leading dimension lda) onto its lower one.
void mirror_upper(double* a, Eigen::Index n, Eigen::Index lda);

// Averages the two triangles of a square matrix.
void symmetrise(Eigen::Ref<Mat> A);

// In-place Cholesky A = L L^T of the leading n x n block of a column-major
// matrix with leading dimension lda (its lower triangle is read and
// overwritten by L; the strict upper triangle is left alone). Returns false
// when the block is not (numerically) positive definite.
bool cholesky_lower(double* a, Eigen::Index n, Eigen::Index lda);
inline bool cholesky_lower(Mat& A) { return cholesky_lower(A.data(), A.rows(), A.rows()); }

// W <- L^{-1} W and W <- L^{-T} W for a row-major W, with L the lower
// triangle of a column-major matrix.
void forward_substitute(const Mat& L, RowMat& W);
void back_substitute(const Mat& L, RowMat& W);

// v <- (L L^T)^{-1} v for one vector.
void cholesky_solve(const Mat& L, Eigen::Ref<Vec> v);

}  // namespace adaptmpc
