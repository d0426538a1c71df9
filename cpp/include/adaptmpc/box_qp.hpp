// Box-constrained quadratic program by projected Newton (Bertsekas 1982, as
// used for control limits by Tassa, Mansard & Todorov 2014):
//   minimise 1/2 x^T H x + g^T x   subject to  lo <= x <= hi.
// The Cholesky factor of H restricted to the free (unclamped) coordinates at
// the solution is kept, so the iLQR backward pass can form feedback gains on
// the free rows only.
#pragma once

#include <vector>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

enum class BoxQPStatus : int {
  kHessianNotPD = -1,     // the free block of H failed its Cholesky factorisation
  kMaxIterations = 0,
  kAllClamped = 1,        // every coordinate sits on a bound, pushing outwards
  kSmallGradient = 2,     // gradient on the free set below tolerance
  kSmallImprovement = 3,  // relative improvement below tolerance
  kNoDescent = 4,         // line search failed to decrease the objective
};

struct BoxQPOptions {
  int max_iter = 100;
  double min_grad = 1e-8;
  double min_rel_improve = 1e-8;
  double step_dec = 0.6;
  double min_step = 1e-22;
  double armijo = 0.1;
};

class BoxQP {
 public:
  // rhs_cols: the most columns solve_free() will be given.
  BoxQP(int n, int rhs_cols, BoxQPOptions opts = {});

  // H: symmetric positive definite in its lower triangle (n x n); x holds the
  // warm start on entry and the solution on exit. Allocates nothing.
  BoxQPStatus solve(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                    const Eigen::Ref<const Vec>& lo, const Eigen::Ref<const Vec>& hi,
                    Eigen::Ref<Vec> x);

  int iterations() const { return iterations_; }
  int num_free() const { return nf_; }
  bool is_free(int i) const { return free_[i] != 0; }
  // Overwrites the free rows of B (n x m) with H_ff^{-1} B_f, using the factor
  // kept from solve(); clamped rows are set to zero.
  void solve_free(Eigen::Ref<RowMat> B);

 private:
  double objective(const Eigen::Ref<const Mat>& H, const Eigen::Ref<const Vec>& g,
                   const Vec& x);
  bool factor_free(const Eigen::Ref<const Mat>& H);
  bool classify(const Eigen::Ref<const Vec>& lo, const Eigen::Ref<const Vec>& hi);

  int n_;
  BoxQPOptions opts_;
  int iterations_ = 0;
  int nf_ = 0;
  std::vector<char> free_, factored_free_;
  std::vector<int> idx_;  // indices of the factored free coordinates
  Mat L_;                 // top-left nf x nf: Cholesky factor of H_ff
  Vec grad_, dir_, xtrial_, Hx_, rhs_;
  Vec tmp_;  // n x rhs_cols, row-major
};

}  // namespace adaptmpc
