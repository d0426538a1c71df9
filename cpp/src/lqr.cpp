#include "adaptmpc/lqr.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

namespace adaptmpc {

QStage::QStage(int dx, int du)
    : dx_(dx), du_(du), VF_(dx, dx + du), v_(dx), Q_(dx + du, dx + du), q_(dx + du) {}

void QStage::form_hessian(const CRowMap& F, const Eigen::Ref<const Mat>& Vxx_next,
                          double gamma) {
  // Only the blocks Qxx, Qxu and Quu are formed: Qux = Qxu^T is never read,
  // which saves a fifth of the F^T Vxx F product. The products are the
  // core's small_product (register-blocked, about twice Eigen's speed here).
  const Eigen::Index n = dx_ + du_;
  // VF = gamma Vxx' F  (F row-major: F(k, j) = F[k n + j])
  small_product(dx_, n, dx_, gamma, Vxx_next.data(), Vxx_next.outerStride(), F.data(), n, 1, false,
                VF_.data(), dx_);
  // [Qxx Qxu] = A^T VF with A = F[:, :dx]: (A^T)(i, k) = F[k n + i], column k of A^T is row k of F
  small_product(dx_, n, dx_, 1.0, F.data(), n, VF_.data(), 1, dx_, false, Q_.data(), n);
  // Quu = B^T VF[:, dx:] with B = F[:, dx:]
  small_product(du_, du_, dx_, 1.0, F.data() + dx_, n, VF_.data() + static_cast<std::ptrdiff_t>(dx_) * dx_, 1,
                dx_, false, Q_.data() + dx_ + static_cast<std::ptrdiff_t>(dx_) * n, n);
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

// dU is small (7 for the arm), where Eigen's dynamic-size kernels spend more
// time in set-up than in arithmetic; these loops are plain and vectorise
// along the contiguous dX-long columns of the column-major Q.
bool UnconstrainedGains::compute(const Mat& Q, const Eigen::Ref<const Vec>& qu, double reg,
                                 Eigen::Ref<RowMat> K, Eigen::Ref<Vec> k) {
  const int dx = dx_, du = du_;
  for (int j = 0; j < du; ++j)
    for (int i = 0; i < du; ++i)
      Quu_(i, j) = 0.5 * (Q(dx + i, dx + j) + Q(dx + j, dx + i)) + (i == j ? reg : 0.0);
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
  // k = -Quu^{-1} q_u;  K = -Quu^{-1} Qux, row i from the columns Q[:dx, dx+j] = Qux[j, :]^T.
  const double* Qp = Q.data();
  const Eigen::Index ld = Q.rows();
  for (int i = 0; i < du; ++i) {
    double s = 0.0;
    for (int j = 0; j < du; ++j) s -= Qinv_(i, j) * qu[j];
    k[i] = s;
    double* Ki = K.data() + static_cast<std::ptrdiff_t>(i) * K.outerStride();
    for (int r = 0; r < dx; ++r) Ki[r] = 0.0;
    for (int j = 0; j < du; ++j) {
      const double a = -Qinv_(i, j);
      const double* col = Qp + (dx + j) * ld;
      for (int r = 0; r < dx; ++r) Ki[r] += a * col[r];
    }
  }
  return true;
}

LQRBackward::LQRBackward(int T, int dx, int du)
    : T_(T), dx_(dx), du_(du), stage_(dx, du), gains_(dx, du), Vxx_(dx, dx), Vx_(dx), Vtmp_(dx, dx), kt_(du) {}

bool LQRBackward::pass(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                       double reg) {
  const int n = dx_ + du_;
  // V_{t+1} is read from the output written at the previous step (V_T = 0).
  Vxx_.setZero();
  Vx_.setZero();
  for (int t = T_ - 1; t >= 0; --t) {
    const CRowMap F(p.F + static_cast<std::ptrdiff_t>(t) * dx_ * n, dx_, n);
    const CRowMap C(p.C + static_cast<std::ptrdiff_t>(t) * n * n, n, n);
    const CVecMap c(p.c + static_cast<std::ptrdiff_t>(t) * n, n);
    const double* f = p.f + static_cast<std::ptrdiff_t>(t) * dx_;
    if (t + 1 < T_) {
      const std::ptrdiff_t next = static_cast<std::ptrdiff_t>(t + 1);
      // Symmetric, so its row-major storage is also its column-major storage.
      const Eigen::Map<const Mat> Vxx_next(out.Vxx + next * dx_ * dx_, dx_, dx_);
      const CVecMap Vx_next(out.Vx + next * dx_, dx_);
      stage_.form_hessian(F, Vxx_next, gamma);
      stage_.form_gradient(F, f, c, Vxx_next, Vx_next, gamma);
    } else {
      stage_.form_hessian(F, Vxx_, gamma);
      stage_.form_gradient(F, f, c, Vxx_, Vx_, gamma);
    }
    // Add the symmetric part of C block by block; Cxx is folded into Vxx
    // below, which saves a pass over the largest block.
    Mat& Q = stage_.Q();
    const Vec& q = stage_.q();
    Q.topRightCorner(dx_, du_) +=
        0.5 * (C.topRightCorner(dx_, du_) + C.bottomLeftCorner(du_, dx_).transpose());
    Q.bottomRightCorner(du_, du_) +=
        0.5 * (C.bottomRightCorner(du_, du_) + C.bottomRightCorner(du_, du_).transpose());

    RowMap K(out.K + static_cast<std::ptrdiff_t>(t) * du_ * dx_, du_, dx_);
    if (!gains_.compute(Q, q.tail(du_), reg, K, kt_)) return false;
    VecMap(out.k + static_cast<std::ptrdiff_t>(t) * du_, du_) = kt_;

    // Vx = q_x + Qux^T k,  Vxx = Qxx + Qux^T K (written symmetrised).
    VecMap Vx(out.Vx + static_cast<std::ptrdiff_t>(t) * dx_, dx_);
    Vx = q.head(dx_);
    Vx.noalias() += Q.topRightCorner(dx_, du_) * kt_;
    Vtmp_ = Q.topLeftCorner(dx_, dx_) + C.topLeftCorner(dx_, dx_);
    small_product(dx_, dx_, du_, 1.0, Q.data() + static_cast<std::ptrdiff_t>(dx_) * n, n, K.data(), dx_, 1, true,
                  Vtmp_.data(), dx_);  // += Qxu K
    RowMap(out.Vxx + static_cast<std::ptrdiff_t>(t) * dx_ * dx_, dx_, dx_) =
        0.5 * (Vtmp_ + Vtmp_.transpose());
    RowMap(out.Quu + static_cast<std::ptrdiff_t>(t) * du_ * du_, du_, du_) = gains_.Quu();
  }
  return true;
}

double LQRBackward::run(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                        double reg) {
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
