// Iterative LQR under time-varying affine dynamics x' = F_t [x; u] + f_t with
// a non-quadratic cost, box limits on u by projected-Newton box-QP inside the
// backward pass, Levenberg-Marquardt regularisation of Quu and a backtracking
// line search. One solver object is sized once and reused at every control
// step; solve() allocates nothing.
#pragma once

#include <Eigen/Cholesky>
#include <optional>
#include <vector>

#include "adaptmpc/box_qp.hpp"
#include "adaptmpc/cost.hpp"
#include "adaptmpc/lqr.hpp"

namespace adaptmpc {

struct ILQROptions {
  double gamma = 1.0;          // discount of the objective sum_t gamma^t l_t + gamma^T l_T
  int max_iter = 20;           // cap on backward/forward iterations
  double tol = 1e-4;           // stop when the relative cost improvement falls below tol
  double reg_init = 0.0;       // initial LM regularisation on Quu's diagonal (then kRegularisation)
  int line_search_steps = 10;  // step sizes 1, 1/2, ..., 2^-(steps-1)
  double armijo = 1e-4;        // accept when actual >= armijo * expected improvement
};

enum class ILQRStatus : int {
  kMaxIterations = 0,
  kConverged = 1,        // relative improvement below tol
  kLineSearchFailed = 2, // no step decreased the cost even at reg_max
  kNotPositiveDefinite = 3,  // Quu stayed indefinite up to reg_max: the nominal, K = 0
  kNonFinite = 4,  // the warm-start rollout overflowed: U is the clipped warm start, K = 0
};

// x_{t+1} = F_t [x_t; u_t] + f_t: the stacks F (T of dx x (dx+du)) and f
// (T of dx x 1), or one model repeated at every step (the stacks' repeated
// form: no copies).
struct ILQRDynamics {
  ConstStack F, f;
};

class ILQR {
 public:
  // u_min and u_max (dU each, u_min < u_max) given together, or neither
  // (unbounded controls).
  ILQR(int T, int dx, int du, std::optional<Vec> u_min, std::optional<Vec> u_max, ILQROptions opts);

  // Optimises from x0 with the warm start u_init (T x du). The solution stays
  // in the solver's buffers until the next call. Throws std::invalid_argument
  // when a stack or the cost does not have the solver's sizes.
  ILQRStatus solve(const Eigen::Ref<const Vec>& x0, const ILQRDynamics& dyn, const Cost& cost,
                   const ConstStack& u_init);

  int T() const { return T_; }
  int dx() const { return dx_; }
  int du() const { return du_; }
  bool bounded() const { return bounded_; }
  const Vec& u_min() const { return u_min_; }
  const Vec& u_max() const { return u_max_; }
  const ILQROptions& options() const { return opts_; }

  const RowMat& X() const { return X_; }    // (T+1, dx)
  const RowMat& U() const { return U_; }    // (T, du)
  const RowMat& k() const { return kff_; }  // (T, du)
  const std::vector<RowMat>& K() const { return K_; }   // T of (du, dx)
  const std::vector<Mat>& Quu() const { return Quu_; }  // T of (du, du), as factorised
  const std::vector<double>& costs() const { return costs_; }  // initial, then each accepted step
  int iterations() const { return iterations_; }
  double reg() const { return reg_; }
  double total_cost() const { return cost_; }

 private:
  // Rolls the policy u = U + alpha k + K (x - X) (without the feedback term:
  // u = U + alpha k) out from x0 into Xn_, Un_.
  double rollout(const Eigen::Ref<const Vec>& x0, const ILQRDynamics& dyn, const Cost& cost,
                 double alpha, bool feedback);
  // Backward passes, raising the regularisation until one succeeds.
  bool backward_regularised(const ILQRDynamics& dyn, const Cost& cost);
  bool backward(const ILQRDynamics& dyn, const Cost& cost);
  void increase_reg();
  void decrease_reg();

  int T_, dx_, du_;
  Vec u_min_, u_max_;
  bool bounded_;
  ILQROptions opts_;

  RowMat X_, U_, Xn_, Un_, kff_;
  std::vector<RowMat> K_;
  std::vector<Mat> Quu_;
  QStage stage_;
  UnconstrainedGains gains_;
  BoxQP qp_;
  Mat Vxx_, Quu_reg_, QuuF_, Quu_default_;
  Vec c_, Vx_, z_, xt_, xnext_, dxb_, ut_, lo_, hi_, kt_, Qk_;
  double dV1_ = 0.0, dV2_ = 0.0;  // expected improvement: alpha dV1 + alpha^2 dV2
  double reg_ = 0.0;
  double cost_ = 0.0;
  int iterations_ = 0;
  std::vector<double> costs_;
};

}  // namespace adaptmpc
