#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

#include "adaptmpc/simd.hpp"

namespace adaptmpc {

namespace {

using Index = Eigen::Index;
using simd::kLanes;
using simd::V;
using simd::load;
using simd::load_kept;
using simd::store;

// How many vectors of the target's width a kernel keeps in flight. The
// product's MR x NR accumulators plus MR loaded vectors and NR broadcasts
// must fit the register file (16 on SSE2 and AVX2, 32 on AVX-512 and NEON)
// without spilling; the chain keeps 2 x kChainVectors accumulators.
constexpr int kProductRows = simd::kProductRowVectors;
constexpr int kProductCols = simd::kProductColumns;
constexpr int kChainVectors = simd::kChainVectors;

// x[0:len] -= sum_k s_k y_k[0:len] over k = 0, 1, ..., count - 1, with
// s_k = s[k * s_stride] and y_k = y + k * y_stride. A block of up to
// kChainVectors vectors stays in registers for the whole sum: x is read and
// written once instead of once per k. Each entry accumulates its even and its
// odd k in two chains that are added at the end, which halves the latency of
// the sum (the critical path of a factorisation or a substitution, whose
// every row waits on the rows before it); the arithmetic is the same for an
// entry whether it sits in a vector lane or in the scalar tail. The result
// goes to out (x itself, or a buffer).
template <int Vectors>
inline void sub_chain_block(const double* x, double* out, const double* y, Index y_stride, const double* s,
                            Index s_stride, Index count) {
  V a[Vectors], b[Vectors];
#pragma GCC unroll 8
  for (int v = 0; v < Vectors; ++v) {
    a[v] = load(x + v * kLanes);
    b[v] = V{};
  }
  Index k = 0;
  for (; k + 2 <= count; k += 2) {
    const double sa = s[k * s_stride], sb = s[(k + 1) * s_stride];
    const double* ya = y + k * y_stride;
    const double* yb = ya + y_stride;
#pragma GCC unroll 8
    for (int v = 0; v < Vectors; ++v) {
      a[v] -= sa * load(ya + v * kLanes);
      b[v] -= sb * load(yb + v * kLanes);
    }
  }
  if (k < count) {
    const double sa = s[k * s_stride];
    const double* ya = y + k * y_stride;
#pragma GCC unroll 8
    for (int v = 0; v < Vectors; ++v) a[v] -= sa * load(ya + v * kLanes);
  }
#pragma GCC unroll 8
  for (int v = 0; v < Vectors; ++v) store(out + v * kLanes, a[v] + b[v]);
}

// The blocks of fewer than kChainVectors vectors: Vectors = 1 .. kChainVectors - 1.
template <int Vectors = kChainVectors - 1>
inline void sub_chain_rest(Index vectors, double* x, const double* y, Index y_stride, const double* s,
                           Index s_stride, Index count) {
  if constexpr (Vectors >= 1) {
    if (vectors == Vectors) {
      sub_chain_block<Vectors>(x, x, y, y_stride, s, s_stride, count);
    } else {
      sub_chain_rest<Vectors - 1>(vectors, x, y, y_stride, s, s_stride, count);
    }
  }
}

}  // namespace

void subtract_chain(double* x, Index len, const double* y, Index y_stride, const double* s, Index s_stride,
                    Index count) {
  if (count <= 0) return;
  constexpr Index block = kChainVectors * kLanes;
  const Index tail = len % kLanes;
  // The last entries that fill no vector: when len allows, one vector that
  // ends at len, from x as it is before any of it is written; its lanes that
  // overlap the last whole vector get the same values there, and only the
  // tail is copied back at the end.
  double last[kLanes];
  if (tail > 0 && len >= kLanes)
    sub_chain_block<1>(x + len - kLanes, last, y + len - kLanes, y_stride, s, s_stride, count);
  Index c0 = 0;
  for (; c0 + block <= len; c0 += block)
    sub_chain_block<kChainVectors>(x + c0, x + c0, y + c0, y_stride, s, s_stride, count);
  const Index vectors = (len - c0) / kLanes;
  sub_chain_rest(vectors, x + c0, y + c0, y_stride, s, s_stride, count);
  c0 += vectors * kLanes;
  if (tail == 0) return;
  if (len >= kLanes) {
    for (Index r = 0; r < tail; ++r) x[c0 + r] = last[kLanes - tail + r];
    return;
  }
  // Fewer than kLanes entries in all: scalars, the same two chains per entry.
  double a[kLanes], b[kLanes];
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

// Rows [0, Rows * kLanes) of columns j .. j + Cols - 1 of C as Rows x Cols
// register accumulators over the whole k loop; see small_product().
template <int Rows, int Cols>
inline void product_block(Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                          Index bj, bool accumulate, double* c, Index ldc) {
  V acc[Cols][Rows];
#pragma GCC unroll 8
  for (int j = 0; j < Cols; ++j)
#pragma GCC unroll 8
    for (int i = 0; i < Rows; ++i) acc[j][i] = V{};
  for (Index k = 0; k < K; ++k) {
    const double* ak = a + k * lda;
    const double* bkp = b + k * bk;
    V ai[Rows];
#pragma GCC unroll 8
    for (int i = 0; i < Rows; ++i) ai[i] = load_kept(ak + i * kLanes);
#pragma GCC unroll 8
    for (int j = 0; j < Cols; ++j) {
      const double bkj = bkp[j * bj];
#pragma GCC unroll 8
      for (int i = 0; i < Rows; ++i) acc[j][i] += ai[i] * bkj;
    }
  }
#pragma GCC unroll 8
  for (int j = 0; j < Cols; ++j) {
    double* cj = c + j * ldc;
#pragma GCC unroll 8
    for (int i = 0; i < Rows; ++i) {
      const V v = alpha * acc[j][i];
      store(cj + i * kLanes, accumulate ? load(cj + i * kLanes) + v : v);
    }
  }
}

// Rows [rows - tail, rows) of columns 0 .. Cols - 1, tail < kLanes (a and c
// point at row 0). When rows >= kLanes: one vector block that ends at the
// last row, through a buffer, of which the tail rows are copied back (the
// other lanes repeat rows already written). Otherwise scalar chains side by
// side. Either way the same arithmetic per entry as in a vector lane.
template <int Cols>
inline void product_tail(Index rows, Index tail, Index K, double alpha, const double* a, Index lda, const double* b,
                         Index bk, Index bj, bool accumulate, double* c, Index ldc) {
  const Index first = rows - tail;
  if (rows >= kLanes) {
    const Index start = rows - kLanes;
    double buffer[Cols * kLanes];
    if (accumulate)
      for (int j = 0; j < Cols; ++j)
        for (Index r = 0; r < kLanes; ++r) buffer[j * kLanes + r] = c[start + r + j * ldc];
    product_block<1, Cols>(K, alpha, a + start, lda, b, bk, bj, accumulate, buffer, kLanes);
    for (int j = 0; j < Cols; ++j)
      for (Index r = first; r < rows; ++r) c[r + j * ldc] = buffer[j * kLanes + (r - start)];
    return;
  }
  double acc[Cols][kLanes] = {};
  for (Index k = 0; k < K; ++k) {
    const double* ak = a + first + k * lda;
    const double* bkp = b + k * bk;
#pragma GCC unroll 8
    for (int j = 0; j < Cols; ++j) {
      const double bkj = bkp[j * bj];
      for (Index r = 0; r < tail; ++r) acc[j][r] += ak[r] * bkj;
    }
  }
#pragma GCC unroll 8
  for (int j = 0; j < Cols; ++j) {
    double* cj = c + first + j * ldc;
    for (Index r = 0; r < tail; ++r) cj[r] = accumulate ? cj[r] + alpha * acc[j][r] : alpha * acc[j][r];
  }
}

// Row blocks of fewer than kProductRows vectors: Rows = 1 .. kProductRows - 1.
template <int Cols, int Rows = kProductRows - 1>
inline void product_rest(Index vectors, Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                         Index bj, bool accumulate, double* c, Index ldc) {
  if constexpr (Rows >= 1) {
    if (vectors == Rows) {
      product_block<Rows, Cols>(K, alpha, a, lda, b, bk, bj, accumulate, c, ldc);
    } else {
      product_rest<Cols, Rows - 1>(vectors, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc);
    }
  }
}

// Rows [0, rows) of Cols columns of C: register blocks down the rows, then
// the rows that fill no vector.
template <int Cols>
inline void product_columns(Index rows, Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                            Index bj, bool accumulate, double* c, Index ldc) {
  constexpr Index block = kProductRows * kLanes;
  Index i0 = 0;
  for (; i0 + block <= rows; i0 += block)
    product_block<kProductRows, Cols>(K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
  const Index vectors = (rows - i0) / kLanes;
  product_rest<Cols>(vectors, K, alpha, a + i0, lda, b, bk, bj, accumulate, c + i0, ldc);
  i0 += vectors * kLanes;
  if (i0 < rows) product_tail<Cols>(rows, rows - i0, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc);
}

// The last columns, fewer than kProductCols: Cols = 1 .. kProductCols - 1.
template <int Cols = kProductCols - 1>
inline void product_columns_rest(Index cols, Index rows, Index K, double alpha, const double* a, Index lda,
                                 const double* b, Index bk, Index bj, bool accumulate, double* c, Index ldc) {
  if constexpr (Cols >= 1) {
    if (cols == Cols) {
      product_columns<Cols>(rows, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc);
    } else {
      product_columns_rest<Cols - 1>(cols, rows, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc);
    }
  }
}

// Columns [0, n) of C in blocks of kProductCols; `rows(j0, cols)` is how
// many leading rows of the block starting at column j0 are wanted.
template <typename RowsOf>
inline void product(Index n, Index K, double alpha, const double* a, Index lda, const double* b, Index bk, Index bj,
                    bool accumulate, double* c, Index ldc, RowsOf rows) {
  Index j = 0;
  for (; j + kProductCols <= n; j += kProductCols)
    product_columns<kProductCols>(rows(j, kProductCols), K, alpha, a, lda, b + j * bj, bk, bj, accumulate,
                                  c + j * ldc, ldc);
  if (j < n)
    product_columns_rest(n - j, rows(j, n - j), K, alpha, a, lda, b + j * bj, bk, bj, accumulate, c + j * ldc, ldc);
}

}  // namespace

// C (m x n, column-major, leading dimension ldc) = alpha A B, or += with
// accumulate, for A (m x K) column-major with leading dimension lda and
// B(k, j) = b[k * bk + j * bj] (any layout). Each entry of C is one chain of
// multiply-adds in k order started from zero, then scaled by alpha (and
// added to C), whatever block it falls in. Blocks of kProductRows vectors of
// rows by kProductCols columns are held in registers for the whole k loop;
// at the core's sizes (tens of rows) Eigen's general product spends more on
// packing its operands than on the arithmetic (bench_core prints both).
void small_product(Index m, Index n, Index K, double alpha, const double* a, Index lda, const double* b,
                   Index bk, Index bj, bool accumulate, double* c, Index ldc) {
  product(n, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc, [m](Index, Index) { return m; });
}

// The same for a square C (n x n) whose upper triangle alone is wanted: the
// column block from j0 computes its rows up to the block's last column,
// rounded up to whole vectors (so a few entries below the diagonal are
// computed too, with the same values as small_product's). About half the
// arithmetic of the full product.
void small_product_upper(Index n, Index K, double alpha, const double* a, Index lda, const double* b, Index bk,
                         Index bj, bool accumulate, double* c, Index ldc) {
  product(n, K, alpha, a, lda, b, bk, bj, accumulate, c, ldc, [n](Index j0, Index cols) {
    const Index last = j0 + cols;  // rows [0, last) hold the block's upper part
    return std::min(n, (last + kLanes - 1) / kLanes * kLanes);
  });
}

// Copies the lower triangle onto the upper one.
void mirror_lower(Eigen::Ref<Mat> A) {
  const Index n = A.rows();
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i) A(j, i) = A(i, j);
}

void mirror_upper(double* a, Index n, Index lda) {
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i) a[i + j * lda] = a[j + i * lda];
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
    const double inv = 1.0 / ljj;
    for (Index i = j + 1; i < n; ++i) cj[i] *= inv;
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
