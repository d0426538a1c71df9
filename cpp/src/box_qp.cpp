#include "adaptmpc/box_qp.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace adaptmpc {

BoxQP::BoxQP(int n, int rhs_cols, BoxQPOptions opts)
    : n_(n), opts_(opts), free_(n, 1), factored_free_(n, 0), idx_(n), L_(n, n), grad_(n),
      dir_(n), xtrial_(n), Hx_(n), rhs_(n), tmp_(n, rhs_cols) {}

double BoxQP::objective(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                        const Vec& x) {
  Hx_.noalias() = H.selfadjointView<Eigen::Lower>() * x;
  return 0.5 * x.dot(Hx_) + g.dot(x);
}

// Updates free_ from grad_ at x; returns true when the free set changed
// compared with the one last factored.
bool BoxQP::classify(const Eigen::Ref<const Vec>& lo, const Eigen::Ref<const Vec>& hi) {
  bool changed = false;
  nf_ = 0;
  for (int i = 0; i < n_; ++i) {
    // Only the coordinates that the gradient pushes further out are clamped.
    const bool clamped = (xtrial_[i] <= lo[i] && grad_[i] > 0.0) ||
                         (xtrial_[i] >= hi[i] && grad_[i] < 0.0);
    free_[i] = clamped ? 0 : 1;
    nf_ += clamped ? 0 : 1;
    changed |= (free_[i] != factored_free_[i]);
  }
  return changed;
}

bool BoxQP::factor_free(const Eigen::Ref<const Mat>& H) {
  int m = 0;
  for (int i = 0; i < n_; ++i) {
    factored_free_[i] = free_[i];
    if (free_[i]) idx_[m++] = i;
  }
  for (int a = 0; a < m; ++a)
    for (int b = 0; b <= a; ++b) L_(a, b) = H(idx_[a], idx_[b]);  // lower, idx ascending
  if (m == 0) return true;
  Eigen::Ref<Mat> block = L_.topLeftCorner(m, m);
  Eigen::LLT<Eigen::Ref<Mat>> llt(block);  // factorises in place
  return llt.info() == Eigen::Success;
}

BoxQPStatus BoxQP::solve(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                         const Eigen::Ref<const Vec>& lo, const Eigen::Ref<const Vec>& hi,
                         Eigen::Ref<Vec> x) {
  x = x.cwiseMax(lo).cwiseMin(hi);
  xtrial_ = x;
  double value = objective(H, g, xtrial_);
  BoxQPStatus status = BoxQPStatus::kMaxIterations;
  std::fill(factored_free_.begin(), factored_free_.end(), 2);  // force a first factorisation
  iterations_ = 0;
  for (int it = 0; it < opts_.max_iter; ++it) {
    iterations_ = it + 1;
    grad_ = g + Hx_;  // Hx_ is H * xtrial_ from objective()
    if (classify(lo, hi) && !factor_free(H)) {
      x = xtrial_;
      return BoxQPStatus::kHessianNotPD;
    }
    if (nf_ == 0) {
      status = BoxQPStatus::kAllClamped;
      break;
    }
    double gnorm2 = 0.0;
    for (int a = 0; a < nf_; ++a) gnorm2 += grad_[idx_[a]] * grad_[idx_[a]];
    if (std::sqrt(gnorm2) < opts_.min_grad) {
      status = BoxQPStatus::kSmallGradient;
      break;
    }
    // Newton direction on the free coordinates, zero on the clamped ones.
    for (int a = 0; a < nf_; ++a) rhs_[a] = -grad_[idx_[a]];
    auto r = rhs_.head(nf_);
    L_.topLeftCorner(nf_, nf_).triangularView<Eigen::Lower>().solveInPlace(r);
    L_.topLeftCorner(nf_, nf_).triangularView<Eigen::Lower>().transpose().solveInPlace(r);
    dir_.setZero();
    for (int a = 0; a < nf_; ++a) dir_[idx_[a]] = r[a];
    const double sdotg = dir_.dot(grad_);  // negative: a descent direction

    // Projected backtracking (Armijo) line search.
    double step = 1.0;
    double trial_value = 0.0;
    bool accepted = false;
    while (step >= opts_.min_step) {
      xtrial_ = (x + step * dir_).cwiseMax(lo).cwiseMin(hi);
      trial_value = objective(H, g, xtrial_);
      if ((trial_value - value) <= opts_.armijo * step * sdotg) {
        accepted = true;
        break;
      }
      step *= opts_.step_dec;
    }
    if (!accepted) {
      xtrial_ = x;
      objective(H, g, xtrial_);
      status = BoxQPStatus::kNoDescent;
      break;
    }
    const double improvement = value - trial_value;
    x = xtrial_;
    value = trial_value;
    if (improvement < opts_.min_rel_improve * std::abs(value)) {
      status = BoxQPStatus::kSmallImprovement;
      break;
    }
  }
  // Make the kept factor match the free set at the returned point.
  xtrial_ = x;
  objective(H, g, xtrial_);
  grad_ = g + Hx_;
  if (classify(lo, hi) && !factor_free(H)) return BoxQPStatus::kHessianNotPD;
  return status;
}

void BoxQP::solve_free(Eigen::Ref<RowMat> B) {
  const int m = static_cast<int>(B.cols());
  auto T = tmp_.topLeftCorner(nf_, m);
  for (int a = 0; a < nf_; ++a) T.row(a) = B.row(idx_[a]);
  L_.topLeftCorner(nf_, nf_).triangularView<Eigen::Lower>().solveInPlace(T);
  L_.topLeftCorner(nf_, nf_).triangularView<Eigen::Lower>().transpose().solveInPlace(T);
  B.setZero();
  for (int a = 0; a < nf_; ++a) B.row(idx_[a]) = T.row(a);
}

}  // namespace adaptmpc
