#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

namespace adaptmpc {

namespace {

using Index = Eigen::Index;

// Eight doubles as one vector register (AVX-512) or two (AVX2); GCC lowers
// the arithmetic to the widest instructions the target has. The reduced
// alignment makes dereferencing an unaligned pointer to it well defined, and
// may_alias lets it read and write the doubles of Eigen's storage without
// breaking strict aliasing.
typedef double V8 __attribute__((vector_size(64), aligned(8), may_alias));

inline V8& at8(double* p) { return *reinterpret_cast<V8*>(p); }
inline const V8& at8(const double* p) { return *reinterpret_cast<const V8*>(p); }

// x[0:len] -= sum_k s_k y_k[0:len] over k = 0, 1, ..., count - 1, with
// s_k = s[k * s_stride] and y_k = y + k * y_stride. Blocks of up to 32
// entries stay in registers for the whole sum: x is read and written once
// instead of once per k. Each entry accumulates its even and its odd k in two
// chains that are added at the end, which halves the latency of the sum (the
// critical path of a factorisation or a substitution, whose every row waits
// on the rows before it); the arithmetic is the same for an entry whether it
// sits in a vector lane or in the scalar tail.
template <int Chunks>
inline void sub_chain_block(double* x, const double* y, Index y_stride, const double* s, Index s_stride,
                            Index count) {
  V8 a0 = at8(x), a1{}, a2{}, a3{}, b0{}, b1{}, b2{}, b3{};
  if constexpr (Chunks > 1) a1 = at8(x + 8);
  if constexpr (Chunks > 2) a2 = at8(x + 16);
  if constexpr (Chunks > 3) a3 = at8(x + 24);
  Index k = 0;
  for (; k + 2 <= count; k += 2) {
    const double sa = s[k * s_stride], sb = s[(k + 1) * s_stride];
    const double* ya = y + k * y_stride;
    const double* yb = ya + y_stride;
    a0 -= sa * at8(ya);
    b0 -= sb * at8(yb);
    if constexpr (Chunks > 1) {
      a1 -= sa * at8(ya + 8);
      b1 -= sb * at8(yb + 8);
    }
    if constexpr (Chunks > 2) {
      a2 -= sa * at8(ya + 16);
      b2 -= sb * at8(yb + 16);
    }
    if constexpr (Chunks > 3) {
      a3 -= sa * at8(ya + 24);
      b3 -= sb * at8(yb + 24);
    }
  }
  if (k < count) {
    const double sa = s[k * s_stride];
    const double* ya = y + k * y_stride;
    a0 -= sa * at8(ya);
    if constexpr (Chunks > 1) a1 -= sa * at8(ya + 8);
    if constexpr (Chunks > 2) a2 -= sa * at8(ya + 16);
    if constexpr (Chunks > 3) a3 -= sa * at8(ya + 24);
  }
  at8(x) = a0 + b0;
  if constexpr (Chunks > 1) at8(x + 8) = a1 + b1;
  if constexpr (Chunks > 2) at8(x + 16) = a2 + b2;
  if constexpr (Chunks > 3) at8(x + 24) = a3 + b3;
}

}  // namespace

void subtract_chain(double* x, Index len, const double* y, Index y_stride, const double* s, Index s_stride,
                    Index count) {
  if (count <= 0) return;
  Index c0 = 0;
  for (; c0 + 32 <= len; c0 += 32) sub_chain_block<4>(x + c0, y + c0, y_stride, s, s_stride, count);
  switch ((len - c0) / 8) {
    case 3:
      sub_chain_block<3>(x + c0, y + c0, y_stride, s, s_stride, count);
      c0 += 24;
      break;
    case 2:
      sub_chain_block<2>(x + c0, y + c0, y_stride, s, s_stride, count);
      c0 += 16;
      break;
    case 1:
      sub_chain_block<1>(x + c0, y + c0, y_stride, s, s_stride, count);
      c0 += 8;
      break;
    default:
      break;
  }
  // The tail (fewer than 8 entries), the same two chains per entry.
  const Index tail = len - c0;
  if (tail == 0) return;
  double a[8], b[8];
  for (Index r = 0; r < tail; ++r) {
    a[r] = x[c0 + r];
    b[r] = 0.0;
  }
  Index k = 0;
  for (; k + 2 <= count; k += 2) {
    const double sa = s[k * s_stride], sb = s[(k + 1) * s_stride];
    const double* ya = y + k * y_stride + c0;
    const double* yb = ya + y_stride;
    for (Index r = 0; r < tail; ++r) {
      a[r] -= sa * ya[r];
      b[r] -= sb * yb[r];
    }
  }
  if (k < count) {
    const double sa = s[k * s_stride];
    const double* ya = y + k * y_stride + c0;
    for (Index r = 0; r < tail; ++r) a[r] -= sa * ya[r];
  }
  for (Index r = 0; r < tail; ++r) x[c0 + r] = a[r] + b[r];
}

namespace {

// Rows [0, 8 * Chunks) of C(:, j) and C(:, j + 1) (Cols = 1 or 2) as register
// accumulators over the whole k loop; see small_product().
template <int Chunks, int Cols>
inline void product_block(Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                          Index bj, bool accumulate, double* c, Index ldc) {
  V8 p0{}, p1{}, p2{}, p3{}, q0{}, q1{}, q2{}, q3{};
  for (Index k = 0; k < K; ++k) {
    const double* ak = a + k * lda;
    const double b0 = b[k * bk];
    const V8 a0 = at8(ak);
    p0 += a0 * b0;
    if constexpr (Cols > 1) q0 += a0 * b[k * bk + bj];
    if constexpr (Chunks > 1) {
      const V8 a1 = at8(ak + 8);
      p1 += a1 * b0;
      if constexpr (Cols > 1) q1 += a1 * b[k * bk + bj];
    }
    if constexpr (Chunks > 2) {
      const V8 a2 = at8(ak + 16);
      p2 += a2 * b0;
      if constexpr (Cols > 1) q2 += a2 * b[k * bk + bj];
    }
    if constexpr (Chunks > 3) {
      const V8 a3 = at8(ak + 24);
      p3 += a3 * b0;
      if constexpr (Cols > 1) q3 += a3 * b[k * bk + bj];
    }
  }
  const V8 acc[2][4] = {{p0, p1, p2, p3}, {q0, q1, q2, q3}};
  for (int col = 0; col < Cols; ++col) {
    double* cj = c + col * ldc;
    for (int ch = 0; ch < Chunks; ++ch) {
      const V8 v = alpha * acc[col][ch];
      if (accumulate) {
        at8(cj + 8 * ch) += v;
      } else {
        at8(cj + 8 * ch) = v;
      }
    }
  }
}

template <int Chunks>
inline void product_rows(Index n, Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                         Index bj, bool accumulate, double* c, Index ldc) {
  Index j = 0;
  for (; j + 2 <= n; j += 2)
    product_block<Chunks, 2>(K, alpha, a, lda, b + j * bj, bk, bj, accumulate, c + j * ldc, ldc);
  if (j < n) product_block<Chunks, 1>(K, alpha, a, lda, b + j * bj, bk, bj, accumulate, c + j * ldc, ldc);
}

}  // namespace

// C (m x n, column-major, leading dimension ldc) = alpha A B, or += with
// accumulate, for A (m x K) column-major with leading dimension lda and
// B(k, j) = b[k * bk + j * bj] (any layout). Each entry of C is one chain of
// multiply-adds in k order started from zero, then scaled by alpha (and
// added to C), whatever block it falls in. Row blocks of up to 32 and pairs
// of columns are held in registers for the whole k loop; at the core's sizes
// (tens of rows) this is about twice as fast as Eigen's general product,
// whose packing costs more than the arithmetic there.
void small_product(Index m, Index n, Index K, double alpha, const double* a, Index lda, const double* b,
                   Index bk, Index bj, bool accumulate, double* c, Index ldc) {
  Index i0 = 0;
  for (; i0 + 32 <= m; i0 += 32) product_rows<4>(n, K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
  switch ((m - i0) / 8) {
    case 3:
      product_rows<3>(n, K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
      i0 += 24;
      break;
    case 2:
      product_rows<2>(n, K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
      i0 += 16;
      break;
    case 1:
      product_rows<1>(n, K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
      i0 += 8;
      break;
    default:
      break;
  }
  const Index tail = m - i0;  // fewer than 8 rows: chains side by side
  if (tail == 0) return;
  for (Index j = 0; j < n; ++j) {
    double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (Index k = 0; k < K; ++k) {
      const double bkj = b[k * bk + j * bj];
      const double* ak = a + i0 + k * lda;
      for (Index r = 0; r < tail; ++r) acc[r] += ak[r] * bkj;
    }
    double* cj = c + i0 + j * ldc;
    for (Index r = 0; r < tail; ++r) cj[r] = accumulate ? cj[r] + alpha * acc[r] : alpha * acc[r];
  }
}

// Copies the lower triangle onto the upper one.
void mirror_lower(Eigen::Ref<Mat> A) {
  const Index n = A.rows();
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i) A(j, i) = A(i, j);
}

void symmetrise(Eigen::Ref<Mat> A) {
  const Index n = A.rows();
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i) {
      const double s = 0.5 * (A(i, j) + A(j, i));
      A(i, j) = s;
      A(j, i) = s;
    }
}

// Left-looking, column by column: column j (from its diagonal down) is
// reduced by the columns before it (subtract_chain, in registers), then
// divided by its diagonal. At d = 39 this is several times faster than
// Eigen's LLT, whose dynamic-size kernels are tuned for large matrices. (A
// blocked variant whose updates are small_products was slower at these
// sizes: the products are too small to pay for their set-up.)
bool cholesky_lower(double* a, Index n, Index lda) {
  for (Index j = 0; j < n; ++j) {
    double* cj = a + j * lda;
    subtract_chain(cj + j, n - j, a + j, lda, a + j, lda, j);
    const double d = cj[j];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double ljj = std::sqrt(d);
    cj[j] = ljj;
    for (Index i = j + 1; i < n; ++i) cj[i] /= ljj;
  }
  return true;
}

// Forward substitution W <- L^{-1} W for a row-major W (n x m), row by row:
// row i is reduced by the rows before it (a register-resident chain along the
// contiguous rows), then scaled by 1 / L(i, i). L is the lower triangle of a
// column-major matrix.
void forward_substitute(const Mat& L, RowMat& W) {
  const Index n = L.rows(), m = W.cols();
  for (Index i = 0; i < n; ++i) {
    double* wi = W.data() + i * m;
    subtract_chain(wi, m, W.data(), m, L.data() + i, n, i);
    const double inv = 1.0 / L(i, i);
    for (Index c = 0; c < m; ++c) wi[c] *= inv;
  }
}

// Back substitution W <- L^{-T} W, last row first: row k is reduced by the
// rows after it, then scaled by 1 / L(k, k).
void back_substitute(const Mat& L, RowMat& W) {
  const Index n = L.rows(), m = W.cols();
  for (Index k = n - 1; k >= 0; --k) {
    double* wk = W.data() + k * m;
    subtract_chain(wk, m, wk + m, m, L.data() + k * n + k + 1, 1, n - k - 1);
    const double inv = 1.0 / L(k, k);
    for (Index c = 0; c < m; ++c) wk[c] *= inv;
  }
}

// v <- L^{-T} L^{-1} v for one vector, both passes column-oriented so that
// each step is an AXPY of independent entries: forward down the contiguous
// columns of L, backward along its rows (the columns of L^T). The divisions
// are reciprocals that do not wait on v.
void cholesky_solve(const Mat& L, Eigen::Ref<Vec> v) {
  const Index n = L.rows();
  const double* l = L.data();
  double* x = v.data();
  for (Index k = 0; k < n; ++k) {
    const double xk = x[k] * (1.0 / l[k * n + k]);
    x[k] = xk;
    const double* lk = l + k * n;
    for (Index i = k + 1; i < n; ++i) x[i] -= xk * lk[i];
  }
  for (Index k = n - 1; k >= 0; --k) {
    const double xk = x[k] * (1.0 / l[k * n + k]);
    x[k] = xk;
    for (Index i = 0; i < k; ++i) x[i] -= xk * l[i * n + k];  // L(k, i)
  }
}

}  // namespace adaptmpc
