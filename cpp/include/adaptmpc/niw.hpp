// The online dynamics estimator of SPEC section 1: recursive moments with a
// forgetting factor (steps 2), the normal-inverse-Wishart MAP posterior
// (step 5), conditioning the joint Gaussian over [x; u; x'] into linear
// dynamics (step 6), and the adaptive forgetting rule of the paper's Eq. 5
// (step 4). Every object is sized once; the per-step calls allocate nothing.
#pragma once

#include <Eigen/Cholesky>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// Running moments mu_hat, D over tuples p = [x_{t-1}; u_{t-1}; x_t]:
//   mu_hat <- beta mu_hat + (1 - beta) p,  D <- beta D + (1 - beta) p p^T,
//   S_hat = D - mu_hat mu_hat^T.
class OnlineNIW {
 public:
  explicit OnlineNIW(int dim);
  int dim() const { return dim_; }
  void update(const Eigen::Ref<const Vec>& p, double beta);
  void reset(const Eigen::Ref<const Vec>& mean, const Eigen::Ref<const Mat>& second_moment);
  const Vec& mean() const { return mu_; }
  const Mat& second_moment() const { return D_; }
  // S_hat = D - mu mu^T, written into `out` (dim x dim).
  void cov(Eigen::Ref<Mat> out) const;

 private:
  int dim_;
  Vec mu_;
  Mat D_;  // kept exactly symmetric (both triangles)
  Vec q_;
};

// NIW MAP posterior (paper Eq. 1 with the standard posterior mean):
//   Sigma = (Phi + N S_hat + N m/(N + m) (mu_hat - mu0)(mu_hat - mu0)^T) / (N + n0)
//   mu    = (m mu0 + N mu_hat) / (m + N)
// The paper prints mu = (m mu0 + n0 mu_hat)/(m + n0), which is not the
// posterior mean of a normal-inverse-Wishart model; we use the standard form.
void niw_map(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat, double N,
             const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0, double m,
             double n0, Eigen::Ref<Vec> mu, Eigen::Ref<Mat> Sigma);

// Conditions N(mu, Sigma) over [a; b] (a the first n_in entries) on a:
//   Fxu = Sigma_ba (Sigma_aa + ridge I)^{-1},  fc = mu_b - Fxu mu_a,
//   F   = Sigma_bb - Fxu (Sigma_aa + ridge I) Fxu^T  (symmetric).
// The ridge goes on the diagonal of Sigma_aa only.
class GaussianConditioner {
 public:
  GaussianConditioner(int dim, int n_in);
  int dim() const { return dim_; }
  int n_in() const { return n_in_; }
  // Writes Fxu^T (n_in x n_out: the memory of a row-major Fxu), fc and F.
  // Throws InvalidArgument when Sigma_aa + ridge I is not positive definite
  // or the conditional covariance has a clearly negative diagonal.
  void condition(const Eigen::Ref<const Vec>& mu, const Eigen::Ref<const Mat>& Sigma, double ridge,
                 Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F);
  // The conditional mean E[b | a] only.
  void predict(const Eigen::Ref<const Vec>& mu, const Eigen::Ref<const Mat>& Sigma, double scale,
               double ridge, const Eigen::Ref<const Vec>& a, Eigen::Ref<Vec> b_mean);

 private:
  bool factor(const Eigen::Ref<const Mat>& Sigma, double scale, double ridge);
  int dim_, n_in_, n_out_;
  Mat Saa_;    // Cholesky factor L of Sigma_aa + ridge I (lower triangle)
  RowMat W_;   // L^{-1} Sigma_ab, then Fxu^T   (n_in x n_out)
  RowMat r_;   // (n_in x 1)
};

struct ForgettingOptions {
  double eta0 = 8.0;      // beta = 1 - eta0 rho
  double nu0 = 1.0;       // N = nu0 / rho
  double beta_min = 0.1;
  double beta_max = 0.99;
  double n_min = 0.1;
  double n_max = 1e4;
  double eps = 1e-12;     // rho = (e_emp + eps) / (e_prior + eps): 0/0 gives 1
  double ridge = 1e-6;
};

struct ForgettingResult {
  double beta, N, rho, err_emp, err_prior;
};

// The paper's Eq. 5: predicts x_t from [x_{t-1}; u_{t-1}] with the empirical
// Gaussian N(mu_hat, S_hat) and the prior Gaussian N(mu0, Phi / n0), then sets
// rho = |x_emp - x_t|^2 / |x_pri - x_t|^2, beta = clip(1 - eta0 rho), N = clip(nu0 / rho).
class ForgettingRule {
 public:
  ForgettingRule(int dim, int n_in, ForgettingOptions opts);
  ForgettingResult update(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat,
                          const Eigen::Ref<const Vec>& mu0, const Eigen::Ref<const Mat>& Phi,
                          double n0, const Eigen::Ref<const Vec>& xu_prev,
                          const Eigen::Ref<const Vec>& x);
  const ForgettingOptions& options() const { return opts_; }

 private:
  ForgettingOptions opts_;
  GaussianConditioner cond_;
  Vec pred_;
};

}  // namespace adaptmpc
