#include "adaptmpc/lqr.hpp"

#include <algorithm>

namespace adaptmpc {

QStage::QStage(int dx, int du)
    : dx_(dx), du_(du), VF_(dx, dx + du), v_(dx), Q_(dx + du, dx + du), q_(dx + du) {}

void QStage::form(const CRowMap& F, const double* f, const Eigen::Ref<const Mat>& C,
                  const Eigen::Ref<const Vec>& c, const Mat& Vxx_next, const Vec& Vx_next,
                  double gamma) {
  // Symmetric products halve the work of the dominant F^T Vxx F term.
  VF_.noalias() = gamma * (Vxx_next.selfadjointView<Eigen::Lower>() * F);
  Q_.triangularView<Eigen::Lower>() = C;
  Q_.triangularView<Eigen::Lower>() += F.transpose() * VF_;
  v_ = Vx_next;
  if (f != nullptr) {
    v_.noalias() += Vxx_next.selfadjointView<Eigen::Lower>() * CVecMap(f, dx_);
  }
  v_ *= gamma;
  q_ = c;
  q_.noalias() += F.transpose() * v_;
}

LQRBackward::LQRBackward(int T, int dx, int du)
    : T_(T), dx_(dx), du_(du), stage_(dx, du), Csym_(dx + du, dx + du), Vxx_(dx, dx), Vx_(dx), Quu_(du, du),
      W_(du, dx), kt_(du), llt_(du) {}

bool LQRBackward::pass(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                       double reg) {
  const int n = dx_ + du_;
  Vxx_.setZero();
  Vx_.setZero();
  for (int t = T_ - 1; t >= 0; --t) {
    const CRowMap F(p.F + static_cast<std::ptrdiff_t>(t) * dx_ * n, dx_, n);
    const CRowMap C(p.C + static_cast<std::ptrdiff_t>(t) * n * n, n, n);
    const CVecMap c(p.c + static_cast<std::ptrdiff_t>(t) * n, n);
    Csym_.triangularView<Eigen::Lower>() = 0.5 * (C + C.transpose());
    stage_.form(F, p.f + static_cast<std::ptrdiff_t>(t) * dx_, Csym_, c, Vxx_, Vx_, gamma);
    const Mat& Q = stage_.Q();
    const Vec& q = stage_.q();

    Quu_.triangularView<Eigen::Lower>() = Q.bottomRightCorner(du_, du_);
    Quu_.diagonal().array() += reg;
    llt_.compute(Quu_);
    if (llt_.info() != Eigen::Success) return false;

    // W = L^{-1} Qux, so K = -L^{-T} W and Qux^T K = -W^T W (kept symmetric).
    W_ = Q.bottomLeftCorner(du_, dx_);
    llt_.matrixL().solveInPlace(W_);
    RowMap K(out.K + static_cast<std::ptrdiff_t>(t) * du_ * dx_, du_, dx_);
    K = -W_;
    llt_.matrixU().solveInPlace(K);

    kt_ = -q.tail(du_);
    llt_.solveInPlace(kt_);
    VecMap(out.k + static_cast<std::ptrdiff_t>(t) * du_, du_) = kt_;

    Vx_ = q.head(dx_);
    Vx_.noalias() += Q.bottomLeftCorner(du_, dx_).transpose() * kt_;
    Vxx_.triangularView<Eigen::Lower>() = Q.topLeftCorner(dx_, dx_);
    Vxx_.selfadjointView<Eigen::Lower>().rankUpdate(W_.transpose(), -1.0);

    RowMap(out.Quu + static_cast<std::ptrdiff_t>(t) * du_ * du_, du_, du_) =
        Quu_.selfadjointView<Eigen::Lower>();
    RowMap(out.Vxx + static_cast<std::ptrdiff_t>(t) * dx_ * dx_, dx_, dx_) =
        Vxx_.selfadjointView<Eigen::Lower>();
    VecMap(out.Vx + static_cast<std::ptrdiff_t>(t) * dx_, dx_) = Vx_;
  }
  return true;
}

double LQRBackward::run(const LQRProblem& p, const LQRSolutionView& out, double gamma,
                        double reg) {
  while (!pass(p, out, gamma, reg)) {
    reg = std::max(kRegMin, kRegFactor * reg);
    if (reg > kRegMax) {
      throw NotPositiveDefinite(
          "lqr_backward: Quu is not positive definite even with regularisation " +
          std::to_string(kRegMax) + " on its diagonal; the cost is not convex in u");
    }
  }
  return reg;
}

}  // namespace adaptmpc
