#include "adaptmpc/ilqr.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace adaptmpc {

ILQR::ILQR(int T, int dx, int du, std::optional<Vec> u_min, std::optional<Vec> u_max, ILQROptions opts)
    : T_(T), dx_(dx), du_(du), bounded_(u_min.has_value()), opts_(opts), X_(T + 1, dx),
      U_(T, du), Xn_(T + 1, dx), Un_(T, du), kff_(T, du), K_(T, RowMat(du, dx)),
      Quu_(T, Mat(du, du)), stage_(dx, du), gains_(dx, du), qp_(du, dx),
      Vxx_(dx, dx), Quu_reg_(du, du), QuuF_(du, du), Quu_default_(du, du),
      c_(dx + du), Vx_(dx), z_(dx + du), xt_(dx), xnext_(dx), dxb_(dx), ut_(du),
      lo_(du), hi_(du), kt_(du), Qk_(du) {
  if (u_min.has_value() != u_max.has_value())
    throw std::invalid_argument("ILQR: u_min and u_max must be given together");
  if (bounded_) {
    if (u_min->size() != du || u_max->size() != du || !(u_min->array() < u_max->array()).all())
      throw std::invalid_argument("ILQR: u_min and u_max must have dU entries with u_min < u_max");
    u_min_ = std::move(*u_min);
    u_max_ = std::move(*u_max);
  } else {
    u_min_ = Vec::Constant(du, -std::numeric_limits<double>::infinity());
    u_max_ = Vec::Constant(du, std::numeric_limits<double>::infinity());
  }
  costs_.reserve(static_cast<std::size_t>(opts_.max_iter) + 1);
}

void ILQR::increase_reg() { reg_ = kRegularisation.raised(reg_); }

void ILQR::decrease_reg() { reg_ = kRegularisation.lowered(reg_); }

double ILQR::rollout(const Eigen::Ref<const Vec>& x0, const ILQRDynamics& dyn, const Cost& cost,
                     double alpha, bool feedback) {
  xt_ = x0;
  double J = 0.0;
  double discount = 1.0;
  for (int t = 0; t < T_; ++t) {
    ut_ = U_.row(t).transpose() + alpha * kff_.row(t).transpose();
    if (feedback) {
      dxb_ = xt_ - X_.row(t).transpose();
      ut_.noalias() += K_[t] * dxb_;
    }
    if (bounded_) ut_ = ut_.cwiseMax(u_min_).cwiseMin(u_max_);
    Xn_.row(t) = xt_.transpose();
    Un_.row(t) = ut_.transpose();
    J += discount * cost.stage(xt_, ut_);
    z_.head(dx_) = xt_;
    z_.tail(du_) = ut_;
    xnext_.noalias() = dyn.F[t] * z_;
    xnext_ += CVecMap(dyn.f.data(t), dx_);
    xt_ = xnext_;
    discount *= opts_.gamma;
  }
  Xn_.row(T_) = xt_.transpose();
  J += discount * cost.terminal(xt_);
  return J;
}

bool ILQR::backward(const ILQRDynamics& dyn, const Cost& cost) {
  const int n = dx_ + du_;
  dV1_ = 0.0;
  dV2_ = 0.0;
  cost.terminal_expand(X_.row(T_).transpose(), Vx_, Vxx_);
  Mat& Q = stage_.Q();
  // Vxx_{t+1}: the terminal Hessian, then the top-left block of Q, which each
  // stage turns into its Vxx in place once its own Q has been read.
  using StridedMap = Eigen::Map<const Mat, 0, Eigen::OuterStride<>>;
  const double* V = Vxx_.data();
  Eigen::Index ldv = dx_;
  for (int t = T_ - 1; t >= 0; --t) {
    xt_ = X_.row(t).transpose();
    ut_ = U_.row(t).transpose();
    const CRowMap F = dyn.F[t];
    const StridedMap Vxx_next(V, dx_, dx_, Eigen::OuterStride<>(ldv));
    stage_.form_hessian(F, Vxx_next, opts_.gamma);
    cost.accumulate(xt_, ut_, c_, Q);  // gradient into c_, Hessian added to Q
    stage_.form_gradient(F, nullptr, c_, Vxx_next, Vx_, opts_.gamma);
    const auto qx = stage_.q().head(dx_);
    const auto qu = stage_.q().tail(du_);

    for (int j = 0; j < du_; ++j)  // Quu from Q's upper triangle
      for (int i = 0; i < du_; ++i) QuuF_(i, j) = Q(dx_ + std::min(i, j), dx_ + std::max(i, j));
    Quu_reg_ = QuuF_;
    Quu_reg_.diagonal().array() += reg_;
    RowMat& K = K_[t];
    if (bounded_) {
      lo_ = u_min_ - ut_;
      hi_ = u_max_ - ut_;
      kt_ = kff_.row(t).transpose();
      if (qp_.solve(Quu_reg_, qu, lo_, hi_, kt_) == BoxQPStatus::kHessianNotPD) return false;
      K = -Q.topRightCorner(dx_, du_).transpose();
      qp_.solve_free(K);
    } else {
      if (!gains_.compute(Q, qu, reg_, K, kt_)) return false;
    }
    kff_.row(t) = kt_.transpose();
    Quu_[t] = Quu_reg_;

    // Value of the (possibly clamped) policy under the unregularised model:
    //   Vx  = qx + K^T (Quu k + qu) + Qux^T k
    //   Vxx = Qxx + K^T Quu K + K^T Qux + Qux^T K = Qxx + Qux^T K - reg K^T K,
    // the last form because (Quu + reg I) K = -Qux on the free rows and K = 0
    // on the clamped ones; it needs one GEMM instead of three.
    Qk_.noalias() = QuuF_ * kt_;
    Qk_ += qu;
    Vx_ = qx;
    Vx_.noalias() += K.transpose() * Qk_;
    Vx_.noalias() += Q.topRightCorner(dx_, du_) * kt_;
    // Qxx + Cxx becomes Vxx_t in place: its upper triangle, then mirrored,
    // since the next (earlier) stage reads it whole.
    small_product_upper(dx_, du_, 1.0, Q.data() + static_cast<std::ptrdiff_t>(dx_) * n, n, K.data(), dx_, 1, true,
                        Q.data(), n);  // += Qxu K
    if (reg_ > 0.0)  // -= reg K^T K; column k of K^T is row k of K
      small_product_upper(dx_, du_, -reg_, K.data(), dx_, K.data(), dx_, 1, true, Q.data(), n);
    mirror_upper(Q.data(), dx_, n);
    V = Q.data();  // the next (earlier) stage reads it before rewriting Q
    ldv = Q.rows();

    // Expected improvement of a step alpha: alpha dV1 + alpha^2 dV2.
    dV1_ = kt_.dot(qu) + opts_.gamma * dV1_;
    Qk_.noalias() = QuuF_ * kt_;
    dV2_ = 0.5 * kt_.dot(Qk_) + opts_.gamma * dV2_;
  }
  return true;
}

bool ILQR::backward_regularised(const ILQRDynamics& dyn, const Cost& cost) {
  while (!backward(dyn, cost)) {
    increase_reg();
    if (kRegularisation.exhausted(reg_)) return false;
  }
  return true;
}

ILQRStatus ILQR::solve(const Eigen::Ref<const Vec>& x0, const ILQRDynamics& dyn,
                       const Cost& cost, const ConstStack& u_init) {
  if (x0.size() != dx_ || cost.dx() != dx_ || cost.du() != du_)
    throw std::invalid_argument("ILQR::solve: x0 or the cost does not have the solver's dX, dU");
  dyn.F.expect("ILQR::solve F", T_, dx_, dx_ + du_);
  dyn.f.expect("ILQR::solve f", T_, dx_, 1);
  u_init.expect("ILQR::solve u_init", T_, 1, du_);
  costs_.clear();
  iterations_ = 0;
  reg_ = opts_.reg_init;
  X_.setZero();
  for (int t = 0; t < T_; ++t) U_.row(t) = u_init[t];
  kff_.setZero();
  for (auto& K : K_) K.setZero();
  // Every output is defined whatever happens below: until a backward pass
  // succeeds the gains are zero and Quu is the cost's own control Hessian
  // (for the end-effector cost, R) with the initial regularisation.
  {
    Mat& Q = stage_.Q();
    Q.setZero();
    ut_ = U_.row(0).transpose();
    cost.accumulate(x0, ut_, c_, Q);
    Quu_default_ = 0.5 * (Q.bottomRightCorner(du_, du_) + Q.bottomRightCorner(du_, du_).transpose());
    Quu_default_.diagonal().array() += reg_;
    for (auto& M : Quu_) M = Quu_default_;
  }
  // The warm start rolled out open loop (no gains yet): the returned controls
  // are the clipped warm start even when the states overflow.
  cost_ = rollout(x0, dyn, cost, 0.0, false);
  X_.swap(Xn_);
  U_.swap(Un_);
  costs_.push_back(cost_);
  if (!std::isfinite(cost_)) return ILQRStatus::kNonFinite;

  ILQRStatus status = ILQRStatus::kMaxIterations;
  bool gains_current = false;  // do K, k belong to the nominal in X_, U_?
  for (int it = 0; it < opts_.max_iter; ++it) {
    if (!backward_regularised(dyn, cost)) {
      // The failed passes left partial gains: return the nominal without them.
      kff_.setZero();
      for (auto& K : K_) K.setZero();
      for (auto& M : Quu_) M = Quu_default_;
      return ILQRStatus::kNotPositiveDefinite;
    }
    gains_current = true;
    const double expected_full = -(dV1_ + dV2_);
    if (expected_full <= opts_.tol * std::abs(cost_)) {
      status = ILQRStatus::kConverged;
      break;
    }
    bool accepted = false;
    double alpha = 1.0;
    double J = cost_;
    for (int s = 0; s < opts_.line_search_steps; ++s, alpha *= 0.5) {
      J = rollout(x0, dyn, cost, alpha, true);
      const double expected = -(alpha * dV1_ + alpha * alpha * dV2_);
      if (std::isfinite(J) && J < cost_ && (cost_ - J) >= opts_.armijo * expected) {
        accepted = true;
        break;
      }
    }
    ++iterations_;
    if (!accepted) {
      increase_reg();
      if (kRegularisation.exhausted(reg_)) {
        status = ILQRStatus::kLineSearchFailed;
        break;
      }
      continue;
    }
    const double improvement = cost_ - J;
    X_.swap(Xn_);
    U_.swap(Un_);
    cost_ = J;
    costs_.push_back(cost_);
    gains_current = false;
    decrease_reg();
    if (improvement < opts_.tol * std::abs(cost_)) {
      status = ILQRStatus::kConverged;
      break;
    }
  }
  // After an accepted step the last gains still describe the returned plan:
  // the policy that produced it is u = U_old + alpha k + K (x - X_old), and
  // since U = U_old + alpha k + K (X - X_old) along the new nominal, the same
  // policy reads u = U + K (x - X). So k is zero and no extra backward pass
  // is needed.
  if (!gains_current) kff_.setZero();
  return status;
}

}  // namespace adaptmpc
