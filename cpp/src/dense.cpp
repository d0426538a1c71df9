#include "adaptmpc/dense.hpp"

#include <cmath>

namespace adaptmpc {

// Copies the lower triangle onto the upper one.
void mirror_lower(Eigen::Ref<Mat> A) {
  const Eigen::Index n = A.rows();
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = j + 1; i < n; ++i) A(j, i) = A(i, j);
}

void symmetrise(Eigen::Ref<Mat> A) {
  const Eigen::Index n = A.rows();
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = j + 1; i < n; ++i) {
      const double s = 0.5 * (A(i, j) + A(j, i));
      A(i, j) = s;
      A(j, i) = s;
    }
}

// In-place Cholesky A = L L^T of the lower triangle of a column-major A,
// column by column with contiguous AXPYs. At d = 39 this is several times
// faster than Eigen's LLT, whose dynamic-size kernels are tuned for large
// matrices. Returns false when A is not positive definite.
bool cholesky_lower(Mat& A) {
  const Eigen::Index n = A.rows();
  double* a = A.data();
  for (Eigen::Index j = 0; j < n; ++j) {
    double* cj = a + j * n;
    for (Eigen::Index k = 0; k < j; ++k) {
      const double ljk = a[k * n + j];
      const double* ck = a + k * n;
      for (Eigen::Index i = j; i < n; ++i) cj[i] -= ljk * ck[i];
    }
    const double d = cj[j];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double inv = 1.0 / std::sqrt(d);
    for (Eigen::Index i = j; i < n; ++i) cj[i] *= inv;
  }
  return true;
}

// Forward substitution W <- L^{-1} W and back substitution W <- L^{-T} W for
// a row-major W (n x m), as row AXPYs of m contiguous entries each; with one
// division per row. L is the lower triangle of a column-major matrix.
void forward_substitute(const Mat& L, RowMat& W) {
  const Eigen::Index n = L.rows(), m = W.cols();
  for (Eigen::Index k = 0; k < n; ++k) {
    double* wk = W.data() + k * m;
    const double inv = 1.0 / L(k, k);
    for (Eigen::Index c = 0; c < m; ++c) wk[c] *= inv;
    const double* lk = L.data() + k * n;  // column k of L
    for (Eigen::Index i = k + 1; i < n; ++i) {
      const double lik = lk[i];
      double* wi = W.data() + i * m;
      for (Eigen::Index c = 0; c < m; ++c) wi[c] -= lik * wk[c];
    }
  }
}

void back_substitute(const Mat& L, RowMat& W) {
  const Eigen::Index n = L.rows(), m = W.cols();
  for (Eigen::Index k = n - 1; k >= 0; --k) {
    double* wk = W.data() + k * m;
    const double* lk = L.data() + k * n;
    for (Eigen::Index i = k + 1; i < n; ++i) {
      const double lik = lk[i];
      const double* wi = W.data() + i * m;
      for (Eigen::Index c = 0; c < m; ++c) wk[c] -= lik * wi[c];
    }
    const double inv = 1.0 / L(k, k);
    for (Eigen::Index c = 0; c < m; ++c) wk[c] *= inv;
  }
}

}  // namespace adaptmpc
