// The online dynamics estimator of the control loop in docs/method.md:
// recursive moments with a forgetting factor (step 4), the
// normal-inverse-Wishart MAP posterior (step 5), conditioning the joint
// Gaussian over [x; u; x'] into linear dynamics (step 6), and the adaptive
// forgetting rule of the paper's Eq. 5 (step 3). Every object is sized once; the per-step calls allocate nothing.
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
  // S_hat = D - mu mu^T, written into `out` (dim x dim), exactly symmetric.
  void cov(Eigen::Ref<Mat> out) const;
  // Its lower triangle only (the same values as cov()'s).
  void cov_lower(Eigen::Ref<Mat> out) const;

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
// The same, reading and writing the lower triangles only (the same values).
void niw_map_lower(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat, double N,
                   const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0, double m,
                   double n0, Eigen::Ref<Vec> mu, Eigen::Ref<Mat> Sigma);

// Conditions N(mu, Sigma) over [a; b] (a the first n_in entries) on a:
//   Fxu = Sigma_ba (Sigma_aa + ridge I)^{-1},  fc = mu_b - Fxu mu_a,
//   F   = Sigma_bb - Fxu (Sigma_aa + ridge I) Fxu^T  (symmetric).
// The ridge goes on the diagonal of Sigma_aa only. Only the lower triangle of
// Sigma is read.
class GaussianConditioner {
 public:
  GaussianConditioner(int dim, int n_in);
  int dim() const { return dim_; }
  int n_in() const { return n_in_; }
  // Writes Fxu^T (n_in x n_out: the memory of a row-major Fxu), fc and F.
  // Returns false (outputs unspecified) when Sigma_aa + ridge I is not
  // positive definite or the conditional covariance has a clearly negative
  // diagonal; condition() throws DegenerateCovariance instead.
  bool try_condition(const Eigen::Ref<const Vec>& mu, const Eigen::Ref<const Mat>& Sigma,
                     double ridge, Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F);
  void condition(const Eigen::Ref<const Vec>& mu, const Eigen::Ref<const Mat>& Sigma, double ridge,
                 Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F);
  // The conditional mean E[b | a] under N(mu, scale Sigma); false when the
  // [a] block (plus the ridge) is not positive definite. With reuse_factor,
  // the factor of the last block is kept, and a call with a bitwise
  // identical block, scale and ridge (a prior whose [x; u] block does not
  // change) reuses it: the same result without the factorisation.
  bool try_predict(const Eigen::Ref<const Vec>& mu, const Eigen::Ref<const Mat>& Sigma, double scale,
                   double ridge, const Eigen::Ref<const Vec>& a, Eigen::Ref<Vec> b_mean,
                   bool reuse_factor);

 private:
  bool factor(const Eigen::Ref<const Mat>& Sigma, double scale, double ridge);
  bool factor_cached(const Eigen::Ref<const Mat>& Sigma, double scale, double ridge);
  int dim_, n_in_, n_out_;
  Mat Saa_;    // Cholesky factor L of scale Sigma_aa + ridge I (lower triangle)
  RowMat W_;   // L^{-1} Sigma_ab, then Fxu^T   (n_in x n_out)
  Vec r_;      // (n_in)
  Mat key_;    // the block Saa_ was last factored from (try_predict only)
  double key_scale_ = 0.0, key_ridge_ = 0.0;
  bool key_valid_ = false;
};

// The forgetting rule's settings. There are no defaults here: they are
// defined once, in the Python layer's adaptmpc.core.ForgettingOptions (the
// paper's eta0 = 8, nu0 = 1, and the bounds it does not give).
struct ForgettingOptions {
  double eta0;      // beta = 1 - eta0 rho
  double nu0;       // N = nu0 / rho
  double beta_min, beta_max;
  double n_min, n_max;
  double ridge;     // on the diagonal of the [x; u] block whenever a Gaussian is conditioned
  // The order of the estimator's step (AdaptiveEstimator::step). false, the
  // paper's: fold p_t into the moments, then predict x_t with them (they
  // have seen it) and with the prior. true: predict x_t with the moments as
  // they were before p_t (an honest one-step prediction), then fold p_t in
  // with the beta just found.
  bool predict_first = false;
};

// rho = (e_emp + kRhoGuard) / (e_prior + kRhoGuard): 0/0 (both models exact) gives 1.
inline constexpr double kRhoGuard = 1e-12;

// The largest |entry| of a tuple folded into the moments: its outer product
// stays finite (1e300), so the moments cannot overflow.
inline constexpr double kMaxTupleMagnitude = 1e150;

struct ForgettingResult {
  double beta, N, rho, err_emp, err_prior;
};

// The paper's Eq. 5: predicts x_t from [x_{t-1}; u_{t-1}] with the empirical
// Gaussian N(mu_hat, S_hat) and the prior Gaussian N(mu0, Phi / n0), then sets
// rho = |x_emp - x_t|^2 / |x_pri - x_t|^2, beta = clip(1 - eta0 rho), N = clip(nu0 / rho).
class ForgettingRule {
 public:
  ForgettingRule(int dim, int n_in, ForgettingOptions opts);
  // False (r unspecified) when either Gaussian cannot predict.
  bool try_update(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat,
                  const Eigen::Ref<const Vec>& mu0, const Eigen::Ref<const Mat>& Phi, double n0,
                  const Eigen::Ref<const Vec>& xu_prev, const Eigen::Ref<const Vec>& x,
                  ForgettingResult& r);
  // The same, throwing DegenerateCovariance when a Gaussian cannot predict.
  ForgettingResult update(const Eigen::Ref<const Vec>& mu_hat, const Eigen::Ref<const Mat>& S_hat,
                          const Eigen::Ref<const Vec>& mu0, const Eigen::Ref<const Mat>& Phi,
                          double n0, const Eigen::Ref<const Vec>& xu_prev,
                          const Eigen::Ref<const Vec>& x);
  const ForgettingOptions& options() const { return opts_; }

 private:
  ForgettingOptions opts_;
  GaussianConditioner empirical_, prior_;  // one each, so the prior's factor can be reused
  Vec pred_;
};

// What one step of the estimator did.
enum class EstimatorStatus : int {
  kOk = 0,
  kForgettingFallback = 1,  // the rule could not predict: beta, N at their lower bounds
  kDegenerate = 2,          // the posterior over [x; u] could not be conditioned
};

// The whole online estimator of one episode (steps 3-6 of the control loop in
// docs/method.md), one allocation-free call per control step. It owns the moments, the
// forgetting factor beta and the weight N of the moments against the prior,
// and every buffer it needs, sized once for (dX, dU):
//   step(p, prior):  fold p = [x_{t-1}; u_{t-1}; x_t] into the moments with
//                    the current beta; the forgetting rule sets beta (for the
//                    next step) and N; then posterior(prior). With
//                    opts.predict_first, the rule first predicts x_t from the
//                    moments without p; p is then folded in with that beta.
//   posterior(prior): the NIW MAP posterior of the moments under the prior
//                    (Phi, mu0, m, n0) with the current N, conditioned on [x; u].
// When the rule cannot predict (a degenerate empirical covariance), beta and
// N fall to their lower bounds (forget fast, lean on the prior).
class AdaptiveEstimator {
 public:
  AdaptiveEstimator(int dx, int du, ForgettingOptions opts, double beta_init, double n_init);
  int dx() const { return dx_; }
  int du() const { return du_; }
  int dim() const { return 2 * dx_ + du_; }
  int n_in() const { return dx_ + du_; }

  // A new episode: moments mu_hat = mean and D = second_moment (for the
  // moments of N(mean, cov): cov + mean mean^T), beta and N at their initial values.
  void reset(const Eigen::Ref<const Vec>& mean, const Eigen::Ref<const Mat>& second_moment);
  EstimatorStatus step(const Eigen::Ref<const Vec>& p, const Eigen::Ref<const Mat>& Phi,
                       const Eigen::Ref<const Vec>& mu0, double m, double n0,
                       Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc, Eigen::Ref<Mat> F);
  EstimatorStatus posterior(const Eigen::Ref<const Mat>& Phi, const Eigen::Ref<const Vec>& mu0,
                            double m, double n0, Eigen::Ref<Mat> Fxu_T, Eigen::Ref<Vec> fc,
                            Eigen::Ref<Mat> F);

  // The NIW parameters of a model linearised at (x, u) (the network and GP
  // priors): mu0 = [x; u; f], Phi = n0 [[alpha I, alpha J^T],
  // [alpha J, alpha J J^T + S]] (J: dx x (dx+du) row-major, S: dx x dx
  // symmetric), into the estimator's own buffers, for the *_linearized
  // calls below. Returns false when they are not finite (overflow).
  bool set_linearized_prior(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                            const Eigen::Ref<const Vec>& f, const CRowMap& J, double alpha,
                            const Eigen::Ref<const Mat>& S, double n0);
  const Mat& linearized_Phi() const { return Phi_lin_; }  // lower triangle only
  const Vec& linearized_mu0() const { return mu0_lin_; }

  double beta() const { return beta_; }
  double N() const { return N_; }
  // The forgetting rule's output at the last step (rho and the errors NaN
  // before the first step and after a fallback), and whether it fell back.
  const ForgettingResult& forgetting() const { return last_; }
  bool forgetting_fell_back() const { return fell_back_; }
  const OnlineNIW& moments() const { return moments_; }

 private:
  int dx_, du_;
  ForgettingOptions opts_;
  double beta_init_, n_init_;
  double beta_, N_;
  OnlineNIW moments_;
  ForgettingRule rule_;
  GaussianConditioner cond_;
  ForgettingResult last_{};
  bool fell_back_ = false;
  Mat S_hat_, Sigma_;
  Vec mu_;
  Mat Phi_lin_, JJt_, Jc_;
  Vec mu0_lin_;
};

}  // namespace adaptmpc
