#include "adaptmpc/box_qp.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

namespace adaptmpc {

// The problems here are tiny (n = dU, 7 for the arm): plain loops over raw
// buffers are several times faster than Eigen's dynamic-size kernels, whose
// set-up costs more than the arithmetic.

BoxQP::BoxQP(int n, int rhs_cols, BoxQPOptions opts)
    : n_(n), opts_(opts), free_(n, 1), factored_free_(n, 0), idx_(n), L_(n, n), grad_(n),
      dir_(n), xtrial_(n), Hx_(n), rhs_(n), tmp_(static_cast<Eigen::Index>(n) * rhs_cols) {}

double BoxQP::objective(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                        const Vec& x) {
  double value = 0.0;
  for (int i = 0; i < n_; ++i) {
    double s = 0.0;
    for (int j = 0; j < n_; ++j) s += H(i, j) * x[j];
    Hx_[i] = s;
    value += x[i] * (0.5 * s + g[i]);
  }
  return value;
}

// Updates free_ from grad_ at xtrial_; returns true when the free set differs
// from the one last factored.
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
  // Cholesky of H restricted to the free coordinates, into L_'s leading
  // m x m block (lower triangle).
  for (int j = 0; j < m; ++j)
    for (int i = j; i < m; ++i) L_(i, j) = H(idx_[i], idx_[j]);
  return cholesky_lower(L_.data(), m, n_);
}

BoxQPStatus BoxQP::solve(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                         const Eigen::Ref<const Vec>& lo, const Eigen::Ref<const Vec>& hi,
                         Eigen::Ref<Vec> x) {
  for (int i = 0; i < n_; ++i) x[i] = std::min(std::max(x[i], lo[i]), hi[i]);
  xtrial_ = x;
  double value = objective(H, g, xtrial_);
  BoxQPStatus status = BoxQPStatus::kMaxIterations;
  std::fill(factored_free_.begin(), factored_free_.end(), 2);  // force a first factorisation
  iterations_ = 0;
  for (int it = 0; it < opts_.max_iter; ++it) {
    iterations_ = it + 1;
    for (int i = 0; i < n_; ++i) grad_[i] = g[i] + Hx_[i];  // Hx_ = H xtrial_ = H x
    if (classify(lo, hi) && !factor_free(H)) return BoxQPStatus::kHessianNotPD;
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
    // Newton direction on the free coordinates (L L^T d = -grad), zero elsewhere.
    for (int a = 0; a < nf_; ++a) {
      double s = -grad_[idx_[a]];
      for (int b = 0; b < a; ++b) s -= L_(a, b) * rhs_[b];
      rhs_[a] = s / L_(a, a);
    }
    for (int a = nf_ - 1; a >= 0; --a) {
      double s = rhs_[a];
      for (int b = a + 1; b < nf_; ++b) s -= L_(b, a) * rhs_[b];
      rhs_[a] = s / L_(a, a);
    }
    dir_.setZero();
    for (int a = 0; a < nf_; ++a) dir_[idx_[a]] = rhs_[a];
    const double sdotg = dir_.dot(grad_);  // negative: a descent direction

    // Projected backtracking (Armijo) line search.
    double step = 1.0;
    double trial_value = 0.0;
    bool accepted = false;
    while (step >= opts_.min_step) {
      for (int i = 0; i < n_; ++i) xtrial_[i] = std::min(std::max(x[i] + step * dir_[i], lo[i]), hi[i]);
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
  for (int i = 0; i < n_; ++i) grad_[i] = g[i] + Hx_[i];
  if (classify(lo, hi) && !factor_free(H)) return BoxQPStatus::kHessianNotPD;
  return status;
}

void BoxQP::solve_free(Eigen::Ref<RowMat> B) {
  const Eigen::Index m = B.cols();
  const Eigen::Index ld = L_.rows();
  // Substitution row by row: each row is reduced by the rows before (after)
  // it in one register-resident chain along its m contiguous entries, then
  // scaled; dividing once per row keeps the long-latency divisions off the
  // inner loop.
  for (int a = 0; a < nf_; ++a) {
    double* ra = tmp_.data() + static_cast<std::ptrdiff_t>(a) * m;
    const double* src = B.data() + static_cast<std::ptrdiff_t>(idx_[a]) * B.outerStride();
    for (Eigen::Index c = 0; c < m; ++c) ra[c] = src[c];
    subtract_chain(ra, m, tmp_.data(), m, L_.data() + a, ld, a);  // L(a, b), b < a
    const double inv = 1.0 / L_(a, a);
    for (Eigen::Index c = 0; c < m; ++c) ra[c] *= inv;
  }
  for (int a = nf_ - 1; a >= 0; --a) {
    double* ra = tmp_.data() + static_cast<std::ptrdiff_t>(a) * m;
    subtract_chain(ra, m, ra + m, m, L_.data() + a * ld + a + 1, 1, nf_ - a - 1);  // L(b, a), b > a
    const double inv = 1.0 / L_(a, a);
    for (Eigen::Index c = 0; c < m; ++c) ra[c] *= inv;
  }
  B.setZero();
  for (int a = 0; a < nf_; ++a) {
    double* dst = B.data() + static_cast<std::ptrdiff_t>(idx_[a]) * B.outerStride();
    const double* ra = tmp_.data() + static_cast<std::ptrdiff_t>(a) * m;
    for (Eigen::Index c = 0; c < m; ++c) dst[c] = ra[c];
  }
}

}  // namespace adaptmpc
