// Finite-horizon discounted LQR backward pass in absolute coordinates
// (SPEC section 2) and the Q-function block it shares with the iLQR solver.
#pragma once

#include <Eigen/Cholesky>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// Regularisation schedule for Quu: on a failed Cholesky the value added to
// Quu's diagonal becomes max(kRegMin, kRegFactor * reg) and the pass restarts
// at the last step; past kRegMax the pass gives up.
constexpr double kRegMin = 1e-6;
constexpr double kRegFactor = 10.0;
constexpr double kRegMax = 1e10;

// Workspace for one stage of the backward recursion:
//   Q = C + gamma F^T Vxx' F,   q = c + gamma F^T (Vx' + Vxx' f).
// Only the lower triangles of Q and Vxx' are formed and read.
class QStage {
 public:
  QStage(int dx, int du);

  // Vxx_next holds a symmetric matrix in its lower triangle. f may be null
  // (deviation coordinates, as in iLQR).
  void form(const CRowMap& F, const double* f, const Eigen::Ref<const Mat>& C,
            const Eigen::Ref<const Vec>& c, const Mat& Vxx_next, const Vec& Vx_next,
            double gamma);

  int dx() const { return dx_; }
  int du() const { return du_; }
  Mat& Q() { return Q_; }
  Vec& q() { return q_; }
  const Mat& Q() const { return Q_; }
  const Vec& q() const { return q_; }

 private:
  int dx_, du_;
  Mat VF_;   // gamma * Vxx' F                    (dx, dx+du)
  Vec v_;    // gamma * (Vx' + Vxx' f)            (dx)
  Mat Q_;    // lower triangle valid              (dx+du, dx+du)
  Vec q_;    //                                    (dx+du)
};

struct LQRProblem {
  int T, dx, du;
  const double* F;  // (T, dx, dx+du) row-major
  const double* f;  // (T, dx)
  const double* C;  // (T, dx+du, dx+du)
  const double* c;  // (T, dx+du)
};

struct LQRSolutionView {
  double* K;    // (T, du, dx)
  double* k;    // (T, du)
  double* Quu;  // (T, du, du)
  double* Vxx;  // (T, dx, dx)
  double* Vx;   // (T, dx)
};

// Preallocated solver for problems of one size. run() allocates nothing.
class LQRBackward {
 public:
  LQRBackward(int T, int dx, int du);
  // Returns the regularisation finally used; throws NotPositiveDefinite when
  // reg would exceed kRegMax.
  double run(const LQRProblem& p, const LQRSolutionView& out, double gamma, double reg);

 private:
  bool pass(const LQRProblem& p, const LQRSolutionView& out, double gamma, double reg);
  int T_, dx_, du_;
  QStage stage_;
  Mat Csym_;  // (C + C^T)/2: only the symmetric part of C enters the cost
  Mat Vxx_;   // lower triangle valid
  Vec Vx_;
  Mat Quu_;
  Mat W_;    // L^{-1} Qux
  Vec kt_;
  Eigen::LLT<Mat> llt_;
};

}  // namespace adaptmpc
