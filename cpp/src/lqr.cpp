#include "adaptmpc/lqr.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

namespace adaptmpc {

QStage::QStage(int dx, int du)
    : dx_(dx), du_(du), VF_(dx, dx + du), v_(dx), Q_(dx + du, dx + du), q_(dx + du) {}

void QStage::form_hessian(const CRowMap& F, const Eigen::Ref<const Mat>& Vxx_next,
                          double gamma) {
  // Q = F^T (gamma Vxx' F) is symmetric: only its upper triangle is formed
  // (Qxx's upper part, Qxu, Quu's upper part), which saves a third of the
  // arithmetic of the two products. F is row-major: F(k, j) = F[k n + j],
  // and column k of F^T is row k of F.
  const Eigen::Index n = dx_ + du_;
  small_product(dx_, n, dx_, gamma, Vxx_next.data(), Vxx_next.outerStride(), F.data(), n, 1, false,
                VF_.data(), dx_);  // VF = gamma Vxx' F
  small_product_upper(n, dx_, 1.0, F.data(), n, VF_.data(), 1, dx_, false, Q_.data(), n);  // Q = F^T VF
}

void QStage::form_gradient(const CRowMap& F, const double* f, const Eigen::Ref<const Vec>& c,
                           const Eigen::Ref<const Mat>& Vxx_next,
                           const Eigen::Ref<const Vec>& Vx_next, double gamma) {
  v_ = Vx_next;
  if (f != nullptr) v_.noalias() += Vxx_next * CVecMap(f, dx_);
  v_ *= gamma;
  q_ = c;
  q_.noalias() += F.transpose() * v_;
}

UnconstrainedGains::UnconstrainedGains(int dx, int du)
    : dx_(dx), du_(du), Quu_(du, du), L_(du, du), Linv_(du, du), Qinv_(du, du) {}

// dU is small (7 for the arm): the factorisation and the inverse are plain
// loops; K = -Quu^{-1} Qux is one small product, K^T = -Qxu Quu^{-1}, down
// the contiguous dX-long columns of Qxu in the column-major Q.
bool UnconstrainedGains::compute(const Mat& Q, const Eigen::Ref<const Vec>& qu, double reg,
                                 Eigen::Ref<RowMat> K, Eigen::Ref<Vec> k) {
  const int dx = dx_, du = du_;
  for (int j = 0; j < du; ++j)
    for (int i = 0; i < du; ++i)  // Quu from Q's upper triangle
      Quu_(i, j) = Q(dx + std::min(i, j), dx + std::max(i, j)) + (i == j ? reg : 0.0);
  // Cholesky Quu = L L^T (only L's lower triangle is read below).
  L_ = Quu_;
  if (!cholesky_lower(L_)) return false;
  // Linv = L^{-1} (lower), Qinv = Linv^T Linv = Quu^{-1}.
  Linv_.setZero();
  for (int i = 0; i < du; ++i) Linv_(i, i) = 1.0 / L_(i, i);
  for (int c = 0; c < du; ++c) {
    for (int i = c + 1; i < du; ++i) {
      double s = 0.0;
      for (int p = c; p < i; ++p) s -= L_(i, p) * Linv_(p, c);
      Linv_(i, c) = s * Linv_(i, i);
    }
  }
  for (int j = 0; j < du; ++j)
    for (int i = 0; i < du; ++i) {
      double s = 0.0;
      for (int p = std::max(i, j); p < du; ++p) s += Linv_(p, i) * Linv_(p, j);
      Qinv_(i, j) = s;
    }
  // k = -Quu^{-1} q_u
  for (int i = 0; i < du; ++i) {
    double s = 0.0;
    for (int j = 0; j < du; ++j) s -= Qinv_(i, j) * qu[j];
    k[i] = s;
  }
  // K^T (dX x dU, column-major: the memory of the row-major K) = -Qxu Qinv
  const Eigen::Index ld = Q.rows();
  small_product(dx, du, du, -1.0, Q.data() + static_cast<std::ptrdiff_t>(dx) * ld, ld, Qinv_.data(), 1, du, false,
                K.data(), K.outerStride());
  return true;
}

LQRBackward::LQRBackward(int T, int dx, int du)
    : T_(T), dx_(dx), du_(du), stage_(dx, du), gains_(dx, du), Vxx_(dx, dx), Vx_(dx), kt_(du) {}

bool LQRBackward::pass(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                       double reg) {
  const int n = dx_ + du_;
  // V_{t+1} is read from the output written at the previous step (V_T = 0).
  Vxx_.setZero();
  Vx_.setZero();
  for (int t = T_ - 1; t >= 0; --t) {
    const CRowMap F = p.F[t];
    const CRowMap C = p.C[t];
    const CVecMap c(p.c.data(t), n);
    const double* f = p.f.data(t);
    if (t + 1 < T_) {
      // Symmetric, so its row-major storage is also its column-major storage.
      const Eigen::Map<const Mat> Vxx_next(out.Vxx.data(t + 1), dx_, dx_);
      const CVecMap Vx_next(out.Vx.data(t + 1), dx_);
      stage_.form_hessian(F, Vxx_next, gamma);
      stage_.form_gradient(F, f, c, Vxx_next, Vx_next, gamma);
    } else {
      stage_.form_hessian(F, Vxx_, gamma);
      stage_.form_gradient(F, f, c, Vxx_, Vx_, gamma);
    }
    // Add the symmetric part of C to Q's upper triangle, block by block;
    // Cxx is added where Vxx is written, which saves a pass over the largest
    // block.
    Mat& Q = stage_.Q();
    const Vec& q = stage_.q();
    for (int j = 0; j < du_; ++j) {
      const int cj = dx_ + j;
      for (int i = 0; i <= cj; ++i) Q(i, cj) += 0.5 * (C(i, cj) + C(cj, i));
    }

    RowMap K = out.K[t];
    if (!gains_.compute(Q, q.tail(du_), reg, K, kt_)) return false;
    VecMap(out.k.data(t), du_) = kt_;

    // Vx = q_x + Qux^T k,  Vxx = Qxx + Qux^T K + Cxx, formed in Q's upper
    // triangle and written out symmetric.
    VecMap Vx(out.Vx.data(t), dx_);
    Vx = q.head(dx_);
    Vx.noalias() += Q.topRightCorner(dx_, du_) * kt_;
    small_product_upper(dx_, du_, 1.0, Q.data() + static_cast<std::ptrdiff_t>(dx_) * n, n, K.data(), dx_, 1, true,
                        Q.data(), n);  // += Qxu K
    double* V = out.Vxx.data(t);
    for (int j = 0; j < dx_; ++j)
      for (int i = 0; i <= j; ++i) {
        const double v = Q(i, j) + 0.5 * (C(i, j) + C(j, i));
        V[i + j * dx_] = v;
        V[j + i * dx_] = v;
      }
    out.Quu[t] = gains_.Quu();
  }
  return true;
}

double LQRBackward::run(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                        double reg) {
  const int n = dx_ + du_;
  p.F.expect("lqr_backward F", T_, dx_, n);
  p.f.expect("lqr_backward f", T_, dx_, 1);
  p.C.expect("lqr_backward C", T_, n, n);
  p.c.expect("lqr_backward c", T_, n, 1);
  for (const Stack* s : {&out.K, &out.k, &out.Quu, &out.Vxx, &out.Vx})
    if (s->repeated()) throw std::invalid_argument("lqr_backward: an output stack cannot be repeated");
  out.K.expect("lqr_backward K", T_, du_, dx_);
  out.k.expect("lqr_backward k", T_, du_, 1);
  out.Quu.expect("lqr_backward Quu", T_, du_, du_);
  out.Vxx.expect("lqr_backward Vxx", T_, dx_, dx_);
  out.Vx.expect("lqr_backward Vx", T_, dx_, 1);
  while (!pass(p, out, gamma, reg)) {
    reg = kRegularisation.raised(reg);
    if (kRegularisation.exhausted(reg)) {
      throw NotPositiveDefinite(
          "lqr_backward: Quu is not positive definite even with regularisation " +
          std::to_string(kRegularisation.max) + " on its diagonal; the cost is not convex in u");
    }
  }
  return reg;
}

}  // namespace adaptmpc
