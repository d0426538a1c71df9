// Checks the core's dense kernels (dense.hpp) against Eigen's reference
// routines on random problems of every size from 1 to 40 (so that every
// register block and every tail is exercised), with leading dimensions
// larger than the sizes. Built and run by `make test` for the build's own
// vector width and, with ADAPTMPC_VECTOR_LANES, for every other width (2, 4
// and 8 doubles), so that each target's blocking is checked on any CPU.
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <random>

#include "adaptmpc/dense.hpp"
#include "adaptmpc/simd.hpp"

using namespace adaptmpc;

namespace {

int failures = 0;
std::mt19937 gen(11);

Mat random(Eigen::Index r, Eigen::Index c) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Mat M(r, c);
  for (Eigen::Index i = 0; i < M.size(); ++i) M.data()[i] = normal(gen);
  return M;
}

Mat random_spd(Eigen::Index n) {
  const Mat A = random(n, n);
  return A * A.transpose() / static_cast<double>(n) + Mat::Identity(n, n);
}

void expect_close(const char* what, Eigen::Index n, const Mat& got, const Mat& want, double tol) {
  const double scale = std::max(1.0, want.cwiseAbs().maxCoeff());
  const double err = (got - want).cwiseAbs().maxCoeff() / scale;
  if (!(err <= tol)) {
    std::printf("%s, size %ld: relative error %.3g > %.3g\n", what, static_cast<long>(n), err, tol);
    ++failures;
  }
}

}  // namespace

int main() {
  for (Eigen::Index n = 1; n <= 40; ++n) {
    // cholesky_lower on a block with a leading dimension larger than n.
    const Mat S = random_spd(n);
    Mat padded = Mat::Constant(n + 3, n, 7.0);
    padded.topRows(n) = S;
    if (!cholesky_lower(padded.data(), n, n + 3)) {
      std::printf("cholesky_lower, size %ld: refused a positive-definite matrix\n", static_cast<long>(n));
      ++failures;
    }
    const Mat L = S.llt().matrixL();
    const Mat got_L = padded.topRows(n).triangularView<Eigen::Lower>();
    expect_close("cholesky_lower", n, got_L, L, 1e-12);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < j; ++i)
        if (padded(i, j) != S(i, j)) {
          std::printf("cholesky_lower, size %ld: wrote the strict upper triangle\n", static_cast<long>(n));
          ++failures;
          i = j = n;
        }
    if (padded(n, 0) != 7.0) {
      std::printf("cholesky_lower, size %ld: wrote past the block\n", static_cast<long>(n));
      ++failures;
    }
    Mat indefinite = S;
    indefinite(n - 1, n - 1) = -1.0;
    if (cholesky_lower(indefinite)) {
      std::printf("cholesky_lower, size %ld: accepted an indefinite matrix\n", static_cast<long>(n));
      ++failures;
    }

    // Substitutions with 1..40 right-hand sides, and the one-vector solve.
    Mat Lc = S;
    cholesky_lower(Lc);
    for (Eigen::Index m : {Eigen::Index(1), Eigen::Index(7), n, Eigen::Index(33)}) {
      const Mat B = random(n, m);
      RowMat W = B;
      forward_substitute(Lc, W);
      expect_close("forward_substitute", n, W, L.triangularView<Eigen::Lower>().solve(B), 1e-11);
      W = B;
      back_substitute(Lc, W);
      expect_close("back_substitute", n, W, L.transpose().triangularView<Eigen::Upper>().solve(B), 1e-11);
    }
    Vec v = random(n, 1);
    const Vec want = S.llt().solve(v);
    cholesky_solve(Lc, v);
    expect_close("cholesky_solve", n, v, want, 1e-11);

    // small_product: A column-major with a padded leading dimension, B in
    // both layouts, overwriting and accumulating.
    for (Eigen::Index K : {Eigen::Index(1), Eigen::Index(7), n}) {
      const Eigen::Index m = n, cols = (n * 7) % 41 + 1;
      const Mat A = random(m + 2, K);
      const Mat B = random(K, cols);
      const RowMat Br = B;
      Mat C = random(m + 1, cols);
      const Mat C0 = C;
      small_product(m, cols, K, 0.5, A.data(), m + 2, B.data(), 1, K, false, C.data(), m + 1);
      expect_close("small_product", n, C.topRows(m), 0.5 * A.topRows(m) * B, 1e-12);
      if (C.row(m) != C0.row(m)) {
        std::printf("small_product, size %ld: wrote past the block\n", static_cast<long>(n));
        ++failures;
      }
      C = C0;
      small_product(m, cols, K, -1.0, A.data(), m + 2, Br.data(), cols, 1, true, C.data(), m + 1);
      expect_close("small_product (+=)", n, C.topRows(m), C0.topRows(m) - A.topRows(m) * B, 1e-12);

      // small_product_upper: the upper triangle of a square product equals
      // small_product's, bit for bit; below the diagonal an entry is either
      // left alone or small_product's value; nothing past the block.
      const Mat Bs = random(K, n);
      const RowMat Bsr = Bs;
      for (const bool accumulate : {false, true}) {
        Mat full = random(n + 1, n);
        Mat upper = full;
        const Mat before = full;
        small_product(n, n, K, 0.75, A.data(), m + 2, Bsr.data(), n, 1, accumulate, full.data(), n + 1);
        small_product_upper(n, K, 0.75, A.data(), m + 2, Bsr.data(), n, 1, accumulate, upper.data(), n + 1);
        bool ok = upper.row(n) == before.row(n);
        for (Eigen::Index j = 0; j < n && ok; ++j)
          for (Eigen::Index i = 0; i < n && ok; ++i)
            ok = i <= j ? upper(i, j) == full(i, j) : (upper(i, j) == full(i, j) || upper(i, j) == before(i, j));
        if (!ok) {
          std::printf("small_product_upper (accumulate %d), size %ld, K %ld: differs from small_product\n",
                      accumulate ? 1 : 0, static_cast<long>(n), static_cast<long>(K));
          ++failures;
        }
        expect_close("small_product_upper against Eigen", n,
                     Mat(upper.topRows(n).triangularView<Eigen::Upper>()),
                     Mat((before.topRows(n) * (accumulate ? 1.0 : 0.0) + 0.75 * A.topRows(m) * Bs)
                             .triangularView<Eigen::Upper>()),
                     1e-12);
      }
    }

    // mirror_upper on a block with a padded leading dimension.
    Mat M = random(n + 2, n);
    const Mat M0 = M;
    mirror_upper(M.data(), n, n + 2);
    bool mirrored = M.bottomRows(2) == M0.bottomRows(2);
    for (Eigen::Index j = 0; j < n && mirrored; ++j)
      for (Eigen::Index i = 0; i < n && mirrored; ++i) mirrored = M(i, j) == M0(std::min(i, j), std::max(i, j));
    if (!mirrored) {
      std::printf("mirror_upper, size %ld: not the upper triangle mirrored\n", static_cast<long>(n));
      ++failures;
    }
  }
  std::printf("dense kernels against Eigen (%d-double vectors, %d x %d product blocks): %s\n", simd::kLanes,
              simd::kProductRowVectors, simd::kProductColumns, failures == 0 ? "all agree" : "FAILED");
  return failures == 0 ? 0 : 1;
}
