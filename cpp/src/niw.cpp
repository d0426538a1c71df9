#include "adaptmpc/niw.hpp"

#include "adaptmpc/dense.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace adaptmpc {


OnlineNIW::OnlineNIW(int dim)
    : dim_(dim), mu_(Vec::Zero(dim)), D_(Mat::Zero(dim, dim)), q_(Vec::Zero(dim)) {}

void OnlineNIW::update(const Eigen::Ref<const Vec>& p, double beta) {
  mu_ = beta * mu_ + (1.0 - beta) * p;
  // D_ij <- beta D_ij + q_i q_j with q = sqrt(1 - beta) p, one pass per
  // column. The product q_i q_j == q_j q_i is exact and beta D is rounded the
  // same on both sides, so D stays symmetric to the last bit (unlike with
  // ((1 - beta) p) p^T), even when a robot at rest feeds the same tuple for a
  // long time.
  q_ = std::sqrt(1.0 - beta) * p;
  for (Eigen::Index j = 0; j < dim_; ++j) D_.col(j) = beta * D_.col(j) + q_[j] * q_;
}

void OnlineNIW::reset(const Eigen::Ref<const Vec>& mean, const Eigen::Ref<const Mat>& second_moment) {
  mu_ = mean;
  D_ = second_moment;
  symmetrise(D_);
}

void OnlineNIW::cov(Eigen::Ref<Mat> out) const {
  // Entry by entry the same arithmetic as cov_lower(), so both give the same
  // lower triangle; the result is exactly symmetric.
  for (Eigen::Index j = 0; j < dim_; ++j) out.col(j) = D_.col(j) - mu_[j] * mu_;
}

void OnlineNIW::cov_lower(Eigen::Ref<Mat> out) const {
  for (Eigen::Index j = 0; j < dim_; ++j)
    out.col(j).tail(dim_ - j) = D_.col(j).tail(dim_ - j) - mu_[j] * mu_.tail(dim_ - j);
}

void niw_map_lower(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat, double N,
                   const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0, double m,
                   double n0, Eigen::Ref<Vec> mu, Eigen::Ref<Mat> Sigma) {
  // One pass over each column's lower part. w w^T with
  // w = sqrt(N m / ((N + m)(N + n0))) (mu_hat - mu0) is the scaled outer
  // product of the NIW posterior.
  const Eigen::Index d = mu_hat.size();
  const double s = 1.0 / (N + n0), sN = s * N;
  mu = std::sqrt(s * N * m / (N + m)) * (mu_hat - mu0);  // scratch: w
  for (Eigen::Index j = 0; j < d; ++j) {
    const Eigen::Index len = d - j;
    Sigma.col(j).tail(len) = s * Phi.col(j).tail(len) + sN * S_hat.col(j).tail(len) + mu[j] * mu.tail(len);
  }
  mu = (m * mu0 + N * mu_hat) / (m + N);
}

void niw_map(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat, double N,
             const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0, double m,
             double n0, Eigen::Ref<Vec> mu, Eigen::Ref<Mat> Sigma) {
  // The lower triangle, mirrored: round-off in Phi and S_hat cannot leave
  // Sigma asymmetric.
  niw_map_lower(mu_hat, S_hat, N, Phi, mu0, m, n0, mu, Sigma);
  mirror_lower(Sigma);
}

GaussianConditioner::GaussianConditioner(int dim, int n_in)
    : dim_(dim), n_in_(n_in), n_out_(dim - n_in), Saa_(n_in, n_in), W_(n_in, dim - n_in),
      r_(n_in), key_(n_in, n_in) {}

bool GaussianConditioner::factor(const Eigen::Ref<const Mat>& Sigma, double scale, double ridge) {
  Saa_ = scale * Sigma.topLeftCorner(n_in_, n_in_);
  Saa_.diagonal().array() += ridge;
  return cholesky_lower(Saa_);
}

bool GaussianConditioner::factor_cached(const Eigen::Ref<const Mat>& Sigma, double scale,
                                        double ridge) {
  if (key_valid_ && scale == key_scale_ && ridge == key_ridge_) {
    bool same = true;
    for (Eigen::Index j = 0; j < n_in_ && same; ++j)  // the factor reads the lower triangle only
      same = std::memcmp(Sigma.data() + j * Sigma.outerStride() + j, key_.data() + j * n_in_ + j,
                         sizeof(double) * static_cast<std::size_t>(n_in_ - j)) == 0;
    if (same) return true;
  }
  key_valid_ = false;
  if (!factor(Sigma, scale, ridge)) return false;
  key_ = Sigma.topLeftCorner(n_in_, n_in_);
  key_scale_ = scale;
  key_ridge_ = ridge;
  key_valid_ = true;
  return true;
}

bool GaussianConditioner::try_condition(const Eigen::Ref<const Vec>& mu,
                                        const Eigen::Ref<const Mat>& Sigma, double ridge,
                                        Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc,
                                        Eigen::Ref<Mat> F) {
  key_valid_ = false;  // Saa_ is about to hold another block
  if (!factor(Sigma, 1.0, ridge)) return false;
  // W = L^{-1} Sigma_ab; F = Sigma_bb - W^T W; Fxu^T = L^{-T} W. Only the
  // lower triangle of Sigma is read (Sigma_ab as Sigma_ba^T).
  W_ = Sigma.bottomLeftCorner(n_out_, n_in_).transpose();
  forward_substitute(Saa_, W_);
  F = Sigma.bottomRightCorner(n_out_, n_out_);
  mirror_lower(F);  // Sigma_bb, whole
  // F -= W^T W (symmetric: its upper triangle, then mirrored); column k of
  // W^T is row k of W
  small_product_upper(n_out_, n_in_, -1.0, W_.data(), n_out_, W_.data(), n_out_, 1, true, F.data(),
                      F.outerStride());
  mirror_upper(F.data(), n_out_, F.outerStride());
  for (int i = 0; i < n_out_; ++i) {
    const double tol = 1e-9 * std::max(1.0, std::abs(Sigma(n_in_ + i, n_in_ + i)));
    if (!(F(i, i) >= -tol)) return false;
  }
  back_substitute(Saa_, W_);
  Fxu_T = W_;
  fc = mu.tail(n_out_);
  fc.noalias() -= W_.transpose() * mu.head(n_in_);
  return true;
}

void GaussianConditioner::condition(const Eigen::Ref<const Vec>& mu,
                                    const Eigen::Ref<const Mat>& Sigma, double ridge,
                                    Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F) {
  if (!try_condition(mu, Sigma, ridge, Fxu_T, fc, F)) {
    throw DegenerateCovariance(
        "Sigma[:n_in, :n_in] + ridge*I is not positive definite, or Sigma is not positive "
        "semi-definite (the conditional covariance of x' given [x; u] has a negative diagonal "
        "entry)");
  }
}

bool GaussianConditioner::try_predict(const Eigen::Ref<const Vec>& mu,
                                      const Eigen::Ref<const Mat>& Sigma, double scale,
                                      double ridge, const Eigen::Ref<const Vec>& a,
                                      Eigen::Ref<Vec> b_mean, bool reuse_factor) {
  if (reuse_factor) {
    if (!factor_cached(Sigma, scale, ridge)) return false;
  } else {
    key_valid_ = false;
    if (!factor(Sigma, scale, ridge)) return false;
  }
  r_ = a - mu.head(n_in_);
  cholesky_solve(Saa_, r_);
  b_mean = mu.tail(n_out_);
  b_mean.noalias() += scale * (Sigma.bottomLeftCorner(n_out_, n_in_) * r_);
  return true;
}

ForgettingRule::ForgettingRule(int dim, int n_in, ForgettingOptions opts)
    : opts_(opts), empirical_(dim, n_in), prior_(dim, n_in), pred_(dim - n_in) {}

bool ForgettingRule::try_update(const Eigen::Ref<const Vec>& mu_hat,
                                const Eigen::Ref<const Mat>& S_hat,
                                const Eigen::Ref<const Vec>& mu0,
                                const Eigen::Ref<const Mat>& Phi, double n0,
                                const Eigen::Ref<const Vec>& xu_prev,
                                const Eigen::Ref<const Vec>& x, ForgettingResult& r) {
  // The empirical moments change at every step; a prior's [x; u] block often
  // does not (a global Gaussian, or alpha I for the linearised priors).
  if (!empirical_.try_predict(mu_hat, S_hat, 1.0, opts_.ridge, xu_prev, pred_, false)) return false;
  r.err_emp = (pred_ - x).squaredNorm();
  if (!prior_.try_predict(mu0, Phi, 1.0 / n0, opts_.ridge, xu_prev, pred_, true)) return false;
  r.err_prior = (pred_ - x).squaredNorm();
  // An overflowed prediction predicts nothing: fall back rather than let
  // NaN into beta and N (and through them into the moments).
  if (!std::isfinite(r.err_emp) || !std::isfinite(r.err_prior)) return false;
  r.rho = (r.err_emp + kRhoGuard) / (r.err_prior + kRhoGuard);
  r.beta = std::clamp(1.0 - opts_.eta0 * r.rho, opts_.beta_min, opts_.beta_max);
  r.N = std::clamp(opts_.nu0 / r.rho, opts_.n_min, opts_.n_max);
  return true;
}

ForgettingResult ForgettingRule::update(const Eigen::Ref<const Vec>& mu_hat,
                                        const Eigen::Ref<const Mat>& S_hat,
                                        const Eigen::Ref<const Vec>& mu0,
                                        const Eigen::Ref<const Mat>& Phi, double n0,
                                        const Eigen::Ref<const Vec>& xu_prev,
                                        const Eigen::Ref<const Vec>& x) {
  ForgettingResult r{};
  if (!try_update(mu_hat, S_hat, mu0, Phi, n0, xu_prev, x, r)) {
    throw DegenerateCovariance(
        "covariance block over [x; u] + ridge*I is not positive definite; cannot predict x'");
  }
  return r;
}

AdaptiveEstimator::AdaptiveEstimator(int dx, int du, ForgettingOptions opts, double beta_init,
                                     double n_init)
    : dx_(dx), du_(du), opts_(opts), beta_init_(beta_init), n_init_(n_init), beta_(beta_init),
      N_(n_init), moments_(2 * dx + du), rule_(2 * dx + du, dx + du, opts),
      cond_(2 * dx + du, dx + du), S_hat_(Mat::Zero(2 * dx + du, 2 * dx + du)),
      Sigma_(Mat::Zero(2 * dx + du, 2 * dx + du)), mu_(2 * dx + du),
      Phi_lin_(Mat::Zero(2 * dx + du, 2 * dx + du)), JJt_(dx, dx), Jc_(dx, dx + du), mu0_lin_(2 * dx + du) {
  // Only the lower triangles of S_hat_ and Sigma_ are ever written; the zero
  // upper ones are copied along by block copies and never read.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  last_ = {beta_init, n_init, nan, nan, nan};
}

void AdaptiveEstimator::reset(const Eigen::Ref<const Vec>& mean,
                              const Eigen::Ref<const Mat>& second_moment) {
  moments_.reset(mean, second_moment);
  beta_ = beta_init_;
  N_ = n_init_;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  last_ = {beta_, N_, nan, nan, nan};
  fell_back_ = false;
}

EstimatorStatus AdaptiveEstimator::step(const Eigen::Ref<const Vec>& p,
                                        const Eigen::Ref<const Mat>& Phi,
                                        const Eigen::Ref<const Vec>& mu0, double m, double n0,
                                        Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc,
                                        Eigen::Ref<Mat> F) {
  const int n_in = dx_ + du_;
  if (!opts_.predict_first) moments_.update(p, beta_);
  moments_.cov_lower(S_hat_);
  EstimatorStatus status = EstimatorStatus::kOk;
  fell_back_ = !rule_.try_update(moments_.mean(), S_hat_, mu0, Phi, n0, p.head(n_in), p.tail(dx_), last_);
  if (!fell_back_) {
    beta_ = last_.beta;
    N_ = last_.N;
  } else {
    beta_ = opts_.beta_min;
    N_ = opts_.n_min;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    last_ = {beta_, N_, nan, nan, nan};
    status = EstimatorStatus::kForgettingFallback;
  }
  if (opts_.predict_first) {  // p_t joins the moments with the beta it has just set
    moments_.update(p, beta_);
    moments_.cov_lower(S_hat_);
  }
  niw_map_lower(moments_.mean(), S_hat_, N_, Phi, mu0, m, n0, mu_, Sigma_);
  if (!cond_.try_condition(mu_, Sigma_, opts_.ridge, Fxu_T, fc, F)) return EstimatorStatus::kDegenerate;
  return status;
}

EstimatorStatus AdaptiveEstimator::posterior(const Eigen::Ref<const Mat>& Phi,
                                             const Eigen::Ref<const Vec>& mu0, double m,
                                             double n0, Eigen::Ref<Mat> Fxu_T,
                                             Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F) {
  // No new transition: the rule has nothing to predict.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  last_ = {beta_, N_, nan, nan, nan};
  fell_back_ = false;
  moments_.cov_lower(S_hat_);
  niw_map_lower(moments_.mean(), S_hat_, N_, Phi, mu0, m, n0, mu_, Sigma_);
  if (!cond_.try_condition(mu_, Sigma_, opts_.ridge, Fxu_T, fc, F)) return EstimatorStatus::kDegenerate;
  return EstimatorStatus::kOk;
}

bool AdaptiveEstimator::set_linearized_prior(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                                             const Eigen::Ref<const Vec>& f, const CRowMap& J, double alpha,
                                             const Eigen::Ref<const Mat>& S, double n0) {
  const int n = dx_ + du_;
  mu0_lin_.head(dx_) = x;
  mu0_lin_.segment(dx_, du_) = u;
  mu0_lin_.tail(dx_) = f;
  // The lower triangle of Phi (all that the step reads): n0 alpha I over
  // [x; u], n0 alpha J below it, n0 (alpha J J^T + S) in the corner.
  const double a = n0 * alpha;
  auto xu = Phi_lin_.topLeftCorner(n, n);
  xu.setZero();
  xu.diagonal().setConstant(a);
  Phi_lin_.bottomLeftCorner(dx_, n) = a * J;
  // J J^T (symmetric): its upper triangle, then mirrored. The product's A
  // is J column-major (a copy), B(k, j) = J(j, k) read from the row-major J.
  Jc_ = J;
  small_product_upper(dx_, n, 1.0, Jc_.data(), dx_, J.data(), 1, n, false, JJt_.data(), dx_);
  mirror_upper(JJt_.data(), dx_, dx_);
  Phi_lin_.bottomRightCorner(dx_, dx_) = a * JJt_ + n0 * S;
  return Phi_lin_.allFinite() && mu0_lin_.allFinite();
}

}  // namespace adaptmpc
