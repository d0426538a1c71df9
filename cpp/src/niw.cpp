#include "adaptmpc/niw.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>

namespace adaptmpc {


OnlineNIW::OnlineNIW(int dim)
    : dim_(dim), mu_(Vec::Zero(dim)), D_(Mat::Zero(dim, dim)), q_(Vec::Zero(dim)) {}

void OnlineNIW::update(const Eigen::Ref<const Vec>& p, double beta) {
  mu_ = beta * mu_ + (1.0 - beta) * p;
  // q q^T with q = sqrt(1 - beta) p is exactly symmetric (q_i q_j == q_j q_i),
  // unlike ((1 - beta) p) p^T; D and S_hat stay symmetric to the last bit even
  // when a robot at rest feeds the same tuple for a long time.
  q_ = std::sqrt(1.0 - beta) * p;
  D_ *= beta;
  D_.noalias() += q_ * q_.transpose();
}

void OnlineNIW::reset(const Eigen::Ref<const Vec>& mean, const Eigen::Ref<const Mat>& second_moment) {
  mu_ = mean;
  D_ = second_moment;
  symmetrise(D_);
}

void OnlineNIW::cov(Eigen::Ref<Mat> out) const {
  out = D_;
  out.noalias() -= mu_ * mu_.transpose();
}

void niw_map(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat, double N,
             const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0, double m,
             double n0, Eigen::Ref<Vec> mu, Eigen::Ref<Mat> Sigma) {
  // Contiguous, vectorised passes; w w^T with w = sqrt(N m / ((N + m)(N + n0)))
  // (mu_hat - mu0) is exactly symmetric (w_i w_j == w_j w_i), and the lower
  // triangle is mirrored at the end so round-off in Phi and S_hat cannot leave
  // Sigma asymmetric.
  const double s = 1.0 / (N + n0);
  mu = std::sqrt(s * N * m / (N + m)) * (mu_hat - mu0);  // scratch: w
  Sigma = s * Phi + (s * N) * S_hat;
  Sigma.noalias() += mu * mu.transpose();
  mirror_lower(Sigma);
  mu = (m * mu0 + N * mu_hat) / (m + N);
}

GaussianConditioner::GaussianConditioner(int dim, int n_in)
    : dim_(dim), n_in_(n_in), n_out_(dim - n_in), Saa_(n_in, n_in), W_(n_in, dim - n_in),
      r_(n_in, 1) {}

bool GaussianConditioner::factor(const Eigen::Ref<const Mat>& Sigma, double scale, double ridge) {
  Saa_ = scale * Sigma.topLeftCorner(n_in_, n_in_);
  Saa_.diagonal().array() += ridge;
  return cholesky_lower(Saa_);
}

void GaussianConditioner::condition(const Eigen::Ref<const Vec>& mu,
                                    const Eigen::Ref<const Mat>& Sigma, double ridge,
                                    Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F) {
  if (!factor(Sigma, 1.0, ridge)) {
    throw InvalidArgument(
        "Sigma[:n_in, :n_in] + ridge*I is not positive definite; the joint covariance over "
        "[x; u] must be positive definite");
  }
  // W = L^{-1} Sigma_ab; F = Sigma_bb - W^T W; Fxu^T = L^{-T} W.
  W_ = Sigma.topRightCorner(n_in_, n_out_);
  forward_substitute(Saa_, W_);
  F = Sigma.bottomRightCorner(n_out_, n_out_);
  F.noalias() -= W_.transpose() * W_;
  mirror_lower(F);
  for (int i = 0; i < n_out_; ++i) {
    const double tol = 1e-9 * std::max(1.0, std::abs(Sigma(n_in_ + i, n_in_ + i)));
    if (!(F(i, i) >= -tol)) {
      throw InvalidArgument(
          "Sigma is not positive semi-definite: the conditional covariance of x' given [x; u] "
          "has a negative diagonal entry");
    }
  }
  back_substitute(Saa_, W_);
  Fxu_T = W_;
  fc = mu.tail(n_out_);
  fc.noalias() -= W_.transpose() * mu.head(n_in_);
}

void GaussianConditioner::predict(const Eigen::Ref<const Vec>& mu,
                                  const Eigen::Ref<const Mat>& Sigma, double scale, double ridge,
                                  const Eigen::Ref<const Vec>& a, Eigen::Ref<Vec> b_mean) {
  if (!factor(Sigma, scale, ridge)) {
    throw InvalidArgument(
        "covariance block over [x; u] + ridge*I is not positive definite; cannot predict x'");
  }
  r_ = a - mu.head(n_in_);
  forward_substitute(Saa_, r_);
  back_substitute(Saa_, r_);
  b_mean = mu.tail(n_out_);
  b_mean.noalias() += scale * (Sigma.bottomLeftCorner(n_out_, n_in_) * r_.col(0));
}

ForgettingRule::ForgettingRule(int dim, int n_in, ForgettingOptions opts)
    : opts_(opts), cond_(dim, n_in), pred_(dim - n_in) {}

ForgettingResult ForgettingRule::update(const Eigen::Ref<const Vec>& mu_hat,
                                        const Eigen::Ref<const Mat>& S_hat,
                                        const Eigen::Ref<const Vec>& mu0,
                                        const Eigen::Ref<const Mat>& Phi, double n0,
                                        const Eigen::Ref<const Vec>& xu_prev,
                                        const Eigen::Ref<const Vec>& x) {
  ForgettingResult r{};
  cond_.predict(mu_hat, S_hat, 1.0, opts_.ridge, xu_prev, pred_);
  r.err_emp = (pred_ - x).squaredNorm();
  cond_.predict(mu0, Phi, 1.0 / n0, opts_.ridge, xu_prev, pred_);
  r.err_prior = (pred_ - x).squaredNorm();
  r.rho = (r.err_emp + opts_.eps) / (r.err_prior + opts_.eps);
  r.beta = std::clamp(1.0 - opts_.eta0 * r.rho, opts_.beta_min, opts_.beta_max);
  r.N = std::clamp(opts_.nu0 / r.rho, opts_.n_min, opts_.n_max);
  return r;
}

}  // namespace adaptmpc
