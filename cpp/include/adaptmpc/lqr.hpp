// Finite-horizon discounted LQR backward pass in absolute coordinates
// (docs/method.md) and the Q-function block it shares with the iLQR solver.
#pragma once

#include <Eigen/Cholesky>

#include "adaptmpc/regularisation.hpp"
#include "adaptmpc/types.hpp"

namespace adaptmpc {

// Workspace for one stage of the backward recursion, without the cost:
//   Q = gamma F^T Vxx' F,   q = c + gamma F^T (Vx' + Vxx' f).
// The caller adds the cost Hessian C where it reads each block, which saves a
// pass over Q. Only Q's upper triangle is formed (Qxx's and Quu's upper
// parts and Qxu; Qux = Qxu^T): entries below the diagonal are not meaningful.
class QStage {
 public:
  QStage(int dx, int du);

  // Q = gamma F^T Vxx' F (its upper triangle); Vxx_next must be symmetric
  // and is read in full.
  void form_hessian(const CRowMap& F, const Eigen::Ref<const Mat>& Vxx_next, double gamma);
  // q = c + gamma F^T (Vx' + Vxx' f); f may be null (deviation coordinates,
  // as in iLQR), and Vxx_next is then not read.
  void form_gradient(const CRowMap& F, const double* f, const Eigen::Ref<const Vec>& c,
                     const Eigen::Ref<const Mat>& Vxx_next, const Eigen::Ref<const Vec>& Vx_next,
                     double gamma);

  Mat& Q() { return Q_; }
  const Vec& q() const { return q_; }

 private:
  int dx_, du_;
  Mat VF_;  // gamma * Vxx' F                    (dx, dx+du)
  Vec v_;   // gamma * (Vx' + Vxx' f)            (dx)
  Mat Q_;   // blocks Qxx, Qxu, Quu; Qux unset   (dx+du, dx+du)
  Vec q_;   //                                    (dx+du)
};

// K = -(Quu + reg I)^{-1} Qux and k = -(Quu + reg I)^{-1} q_u by Cholesky,
// reading the upper triangle of a symmetric Q (dX+dU square): Quu's upper
// part and Qxu.
class UnconstrainedGains {
 public:
  UnconstrainedGains(int dx, int du);
  // Returns false when Quu + reg I is not positive definite.
  bool compute(const Mat& Q, const Eigen::Ref<const Vec>& qu, double reg, Eigen::Ref<RowMat> K,
               Eigen::Ref<Vec> k);
  const Mat& Quu() const { return Quu_; }  // Quu + reg I, symmetrised

 private:
  int dx_, du_;
  Mat Quu_, L_, Linv_, Qinv_;
};

// x_{t+1} = F_t [x_t; u_t] + f_t, stage cost 1/2 z^T C_t z + z^T c_t: the
// stacks F (T of dx x (dx+du)), f (T of dx x 1), C (T of n x n), c (T of n x 1).
struct LQRProblem {
  ConstStack F, f, C, c;
};

// The solution's stacks: K (T of du x dx), k (T of du x 1), Quu (T of du x du),
// Vxx (T of dx x dx), Vx (T of dx x 1).
struct LQRSolutionView {
  Stack K, k, Quu, Vxx, Vx;
};

// Preallocated solver for problems of one size. run() allocates nothing.
class LQRBackward {
 public:
  LQRBackward(int T, int dx, int du);
  // On a failed Cholesky the pass restarts at the last step with the
  // regularisation raised by kRegularisation. Returns the regularisation
  // finally used; throws NotPositiveDefinite when it is exhausted, and
  // std::invalid_argument when a stack does not have the solver's sizes.
  double run(const LQRProblem& p, const LQRSolutionView& out, double gamma, double reg);

 private:
  bool pass(const LQRProblem& p, const LQRSolutionView& out, double gamma, double reg);
  int T_, dx_, du_;
  QStage stage_;
  UnconstrainedGains gains_;
  Mat Vxx_;  // zero: V_T
  Vec Vx_;
  Vec kt_;
};

}  // namespace adaptmpc
