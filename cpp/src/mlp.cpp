#include "adaptmpc/mlp.hpp"

#include <cmath>
#include <stdexcept>

#include "adaptmpc/dense.hpp"
#include "adaptmpc/plan_models.hpp"

namespace adaptmpc {

namespace {

void expect_size(const char* what, Eigen::Index rows, Eigen::Index cols, Eigen::Index want_rows,
                 Eigen::Index want_cols) {
  if (rows != want_rows || cols != want_cols)
    throw std::invalid_argument(std::string("DynamicsMLP: ") + what + " must be " + std::to_string(want_rows) + " x " +
                                std::to_string(want_cols) + ", got " + std::to_string(rows) + " x " +
                                std::to_string(cols));
}

// The activation at z into h and its derivative into g, entry by entry.
void activate(Activation a, const double* z, double* h, double* g, Eigen::Index n) {
  switch (a) {
    case Activation::kReLU:
      for (Eigen::Index i = 0; i < n; ++i) {
        const bool on = z[i] > 0.0;
        h[i] = on ? z[i] : 0.0;
        g[i] = on ? 1.0 : 0.0;
      }
      break;
    case Activation::kSiLU:
      for (Eigen::Index i = 0; i < n; ++i) {
        const double s = 1.0 / (1.0 + std::exp(-z[i]));
        h[i] = z[i] * s;
        g[i] = s * (1.0 + z[i] * (1.0 - s));
      }
      break;
    case Activation::kTanh:
      for (Eigen::Index i = 0; i < n; ++i) {
        const double t = std::tanh(z[i]);
        h[i] = t;
        g[i] = 1.0 - t * t;
      }
      break;
  }
}

}  // namespace

DynamicsMLP::DynamicsMLP(MLPWeights w) : w_(std::move(w)) {
  const int dx = w_.dx, du = w_.du, n = dx + du;
  if (dx < 1 || du < 1) throw std::invalid_argument("DynamicsMLP: dx and du must be >= 1");
  n_in_ = (w_.context ? 2 : 1) * n;
  off_ = n_in_ - n;
  h1_ = static_cast<int>(w_.W1.rows());
  h2_ = static_cast<int>(w_.W2.rows());
  n_acc_ = static_cast<int>(w_.W3.rows());
  expect_size("W1", w_.W1.rows(), w_.W1.cols(), h1_, n_in_);
  expect_size("W2", w_.W2.rows(), w_.W2.cols(), h2_, h1_);
  expect_size("W3", w_.W3.rows(), w_.W3.cols(), n_acc_, h2_);
  expect_size("b1", w_.b1.size(), 1, h1_, 1);
  expect_size("b2", w_.b2.size(), 1, h2_, 1);
  expect_size("b3", w_.b3.size(), 1, n_acc_, 1);
  expect_size("in_mean", w_.in_mean.size(), 1, n_in_, 1);
  expect_size("in_std", w_.in_std.size(), 1, n_in_, 1);
  expect_size("acc_mean", w_.acc_mean.size(), 1, n_acc_, 1);
  expect_size("acc_std", w_.acc_std.size(), 1, n_acc_, 1);
  expect_size("base", w_.base.rows(), w_.base.cols(), dx, n);
  expect_size("gain", w_.gain.rows(), w_.gain.cols(), dx, n_acc_);
  if (!(w_.in_std.array() > 0.0).all()) throw std::invalid_argument("DynamicsMLP: in_std must be > 0");
  // Each state row takes at most one acceleration (the integration's
  // structure): the Jacobian's rows are base + gain * da without a product.
  gain_row_.assign(static_cast<std::size_t>(dx), -1);
  gain_val_.assign(static_cast<std::size_t>(dx), 0.0);
  for (int i = 0; i < dx; ++i)
    for (int k = 0; k < n_acc_; ++k)
      if (w_.gain(i, k) != 0.0) {
        if (gain_row_[static_cast<std::size_t>(i)] >= 0)
          throw std::invalid_argument("DynamicsMLP: a state row takes two accelerations in gain");
        gain_row_[static_cast<std::size_t>(i)] = k;
        gain_val_[static_cast<std::size_t>(i)] = w_.gain(i, k);
      }
  w1_ = w_.W1.rightCols(n);
  for (int j = 0; j < n; ++j) w1_.col(j) /= w_.in_std[off_ + j];
  w1t_ = w1_.transpose();
  base_ = w_.base;
  a3_ = w_.acc_std.asDiagonal() * w_.W3;
  size_for(16);
}

void DynamicsMLP::size_for(int T) {
  if (T <= capacity_) return;
  const int n = w_.dx + w_.du;
  Z_.resize(n_in_, T);
  Z1_.resize(h1_, T);
  H1_.resize(h1_, T);
  G1_.resize(h1_, T);
  Z2_.resize(h2_, T);
  H2_.resize(h2_, T);
  G2_.resize(h2_, T);
  A_.resize(n_acc_, T);
  M3_.resize(static_cast<Eigen::Index>(T) * n_acc_, h2_);
  M2_.resize(static_cast<Eigen::Index>(T) * n_acc_, h1_);
  DAt_.resize(n, static_cast<Eigen::Index>(T) * n_acc_);
  capacity_ = T;
}

void DynamicsMLP::linearize(const ConstStack& x_prev, const ConstStack& u_prev, const ConstStack& x,
                            const ConstStack& u, const Stack& f, const Stack& J) {
  const int T = x.count(), dx = w_.dx, du = w_.du, n = dx + du;
  x.expect("DynamicsMLP x", T, dx, 1);
  u.expect("DynamicsMLP u", T, du, 1);
  if (w_.context) {
    x_prev.expect("DynamicsMLP x_prev", T, dx, 1);
    u_prev.expect("DynamicsMLP u_prev", T, du, 1);
  }
  f.expect("DynamicsMLP f", T, dx, 1);
  J.expect("DynamicsMLP J", T, dx, n);
  size_for(T);
  // The buffers hold capacity_ contexts: a context's block of the stacked
  // Jacobian products starts at t * n_acc in a matrix of m rows.
  const Eigen::Index m = static_cast<Eigen::Index>(capacity_) * n_acc_;
  // Normalised inputs, one column per context.
  for (int t = 0; t < T; ++t) {
    double* z = Z_.data() + static_cast<std::ptrdiff_t>(t) * n_in_;
    if (w_.context) {
      for (int i = 0; i < dx; ++i) z[i] = x_prev.data(t)[i];
      for (int i = 0; i < du; ++i) z[dx + i] = u_prev.data(t)[i];
    }
    for (int i = 0; i < dx; ++i) z[off_ + i] = x.data(t)[i];
    for (int i = 0; i < du; ++i) z[off_ + dx + i] = u.data(t)[i];
    for (int i = 0; i < n_in_; ++i) z[i] = (z[i] - w_.in_mean[i]) / w_.in_std[i];
  }
  // Forward, all contexts through each layer at once: Z1 = W1 Z + b1, ...
  auto Z1 = Z1_.leftCols(T), Z2 = Z2_.leftCols(T), A = A_.leftCols(T);
  Z1.noalias() = w_.W1 * Z_.leftCols(T);
  Z1.colwise() += w_.b1;
  activate(w_.activation, Z1_.data(), H1_.data(), G1_.data(), static_cast<Eigen::Index>(h1_) * T);
  Z2.noalias() = w_.W2 * H1_.leftCols(T);
  Z2.colwise() += w_.b2;
  activate(w_.activation, Z2_.data(), H2_.data(), G2_.data(), static_cast<Eigen::Index>(h2_) * T);
  A.noalias() = w_.W3 * H2_.leftCols(T);
  for (int t = 0; t < T; ++t) A.col(t) = (A.col(t) + w_.b3).cwiseProduct(w_.acc_std) + w_.acc_mean;
  // Jacobian from the output side (the accelerations are fewer than the
  // inputs): da_t = (a3 diag(g2_t)) W2 diag(g1_t) w1, the contexts' blocks
  // stacked so that each product is one for all of them.
  const Eigen::Index rows = static_cast<Eigen::Index>(T) * n_acc_;
  for (int t = 0; t < T; ++t)
    M3_.middleRows(static_cast<Eigen::Index>(t) * n_acc_, n_acc_) = a3_ * G2_.col(t).asDiagonal();
  small_product(rows, h1_, h2_, 1.0, M3_.data(), m, w_.W2.data(), 1, h2_, false, M2_.data(), m);
  for (int t = 0; t < T; ++t)
    M2_.middleRows(static_cast<Eigen::Index>(t) * n_acc_, n_acc_) *= G1_.col(t).asDiagonal();
  // DA^T (dx+du, T n_acc) = w1^T M2^T, so that each acceleration's row of
  // the Jacobian is a contiguous column below.
  small_product(n, rows, h1_, 1.0, w1t_.data(), n, M2_.data(), m, 1, false, DAt_.data(), n);
  // x' = base [x; u] + gain a, and its Jacobian base + gain da (base held
  // row-major, so that both are row copies and one matrix-vector product).
  for (int t = 0; t < T; ++t) {
    VecMap ft(f.data(t), dx);
    ft.noalias() = base_.leftCols(dx) * CVecMap(x.data(t), dx);
    ft.noalias() += base_.rightCols(du) * CVecMap(u.data(t), du);
    auto Jt = J[t];
    Jt = base_;
    const Eigen::Index r0 = static_cast<Eigen::Index>(t) * n_acc_;
    for (int i = 0; i < dx; ++i) {
      const int k = gain_row_[static_cast<std::size_t>(i)];
      if (k < 0) continue;
      const double g = gain_val_[static_cast<std::size_t>(i)];
      ft[i] += g * A(k, t);
      Jt.row(i) += g * DAt_.col(r0 + k).transpose();
    }
  }
}

bool DynamicsMLP::along_plan(const Eigen::Ref<const Vec>& x, const ConstStack& U, const CRowMap& Fxu,
                             const Eigen::Ref<const Vec>& fc, const Eigen::Ref<const Vec>& f0, const CRowMap& J0,
                             const Stack& F, const Stack& f) {
  const int H = U.count(), dx = w_.dx, du = w_.du, n = dx + du;
  U.expect("along_plan U", H, 1, du);
  const auto sz = [](int a, int b) { return static_cast<std::size_t>(a) * static_cast<std::size_t>(b); };
  X_.resize(sz(H, dx));  // no-ops once sized for this horizon
  Xp_.resize(sz(H, dx));
  Up_.resize(sz(H, du));
  fk_.resize(sz(H, dx));
  Jk_.resize(sz(H, dx) * static_cast<std::size_t>(n));
  const Stack X(X_.data(), H, 1, dx);
  // The warm start rolled out under the current model: the nominal's H states.
  if (!rollout(x, ConstStack(Fxu.data(), H - 1, dx, n, true), ConstStack(fc.data(), H - 1, dx, 1, true),
               ConstStack(U.data(0), H - 1, 1, du), X))
    return false;
  // The contexts (X[t-1], U[t-1], X[t], U[t]) of steps 1 .. H-1; step 0's is the given one.
  for (int t = 1; t < H; ++t) {
    std::copy(X_.data() + sz(t - 1, dx), X_.data() + sz(t, dx), Xp_.data() + sz(t, dx));
    std::copy(U.data(t - 1), U.data(t - 1) + du, Up_.data() + sz(t, du));
  }
  std::copy(f0.data(), f0.data() + dx, fk_.data());
  std::copy(J0.data(), J0.data() + sz(dx, n), Jk_.data());
  if (H > 1)
    linearize(ConstStack(Xp_.data() + dx, H - 1, dx, 1), ConstStack(Up_.data() + du, H - 1, du, 1),
              ConstStack(X_.data() + dx, H - 1, dx, 1), ConstStack(U.data(1), H - 1, du, 1),
              Stack(fk_.data() + dx, H - 1, dx, 1), Stack(Jk_.data() + sz(dx, n), H - 1, dx, n));
  for (double v : fk_)
    if (!std::isfinite(v)) return false;
  for (double v : Jk_)
    if (!std::isfinite(v)) return false;
  return shift_along(Fxu, fc, ConstStack(fk_.data(), H, dx, 1), ConstStack(Jk_.data(), H, dx, n),
                     ConstStack(X_.data(), H, 1, dx), U, F, f);
}

}  // namespace adaptmpc
