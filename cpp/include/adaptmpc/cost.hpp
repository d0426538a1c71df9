// Stage and terminal costs for the iLQR solver, with analytic gradients and
// positive semi-definite Hessians.
#pragma once

#include <vector>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// A cost l(x, u) summed over the horizon plus a terminal cost l_T(x).
// accumulate() writes the gradient c = [l_x; l_u] and adds a symmetric PSD
// Hessian of the stage cost into H (its Qxx, Qxu and Quu blocks; H's Qux
// block may be left untouched), so the solver needs no zeroed scratch matrix;
// expand() writes both. terminal_expand() writes gradient and Hessian in x.
class Cost {
 public:
  virtual ~Cost() = default;
  virtual int dx() const = 0;
  virtual int du() const = 0;
  virtual double stage(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u) const = 0;
  virtual double terminal(const Eigen::Ref<const Vec>& x) const = 0;
  virtual void accumulate(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                          Eigen::Ref<Vec> c, Eigen::Ref<Mat> H) const = 0;
  void expand(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u, Eigen::Ref<Vec> c,
              Eigen::Ref<Mat> C) const {
    C.setZero();
    accumulate(x, u, c, C);
  }
  virtual void terminal_expand(const Eigen::Ref<const Vec>& x, Eigen::Ref<Vec> c,
                               Eigen::Ref<Mat> C) const = 0;
};

// The paper's end-effector cost (Sec. VI.A):
//   s(x)   = w d^2 + v log(d^2 + alpha) + 1/2 (x - x_ref)^T Q (x - x_ref)
//   l(x,u) = s(x) + 1/2 u^T R u,        l_T(x) = terminal_weight * s(x)
// where d^2 = sum_j |x[i_j : i_j+3] - target_j|^2 over the point slices, i.e.
// d is the distance of the stacked points from their stacked targets.
// The Hessian of r(d) = w d^2 + v log(d^2 + alpha) in the stacked error e is
// a I + (lambda_e - a) e e^T/|e|^2 with a = 2(w + v/s), s = d^2 + alpha and
// lambda_e = 2w + 2v(alpha - d^2)/s^2 its curvature along e; lambda_e can be
// negative away from the target, so it is clipped at zero (the PSD projection
// of the exact Hessian, equal to it wherever the exact one is PSD).
class EndEffectorCost final : public Cost {
 public:
  EndEffectorCost(int dx, int du, std::vector<int> point_index, const RowMat& targets,
                  const Mat& R, double w, double v, double alpha, const Mat& Q, const Vec& x_ref,
                  double terminal_weight);

  int dx() const override { return dx_; }
  int du() const override { return du_; }
  double stage(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u) const override {
    return stage_at(x, u, targets_.data());
  }
  double terminal(const Eigen::Ref<const Vec>& x) const override { return terminal_at(x, targets_.data()); }
  void accumulate(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                  Eigen::Ref<Vec> c, Eigen::Ref<Mat> H) const override {
    accumulate_at(x, u, c, H, targets_.data());
  }
  void terminal_expand(const Eigen::Ref<const Vec>& x, Eigen::Ref<Vec> c,
                       Eigen::Ref<Mat> C) const override {
    terminal_expand_at(x, c, C, targets_.data());
  }

  // Squared distance d^2 of the stacked points from their targets.
  double distance_sq(const Eigen::Ref<const Vec>& x) const { return distance_sq_at(x, targets_.data()); }
  void set_targets(const RowMat& targets);

  // The same functions against other targets (P x 3, row-major), which the
  // cost does not own: see RetargetedCost.
  double stage_at(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u, const double* targets) const;
  double terminal_at(const Eigen::Ref<const Vec>& x, const double* targets) const;
  void accumulate_at(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u, Eigen::Ref<Vec> c,
                     Eigen::Ref<Mat> H, const double* targets) const;
  void terminal_expand_at(const Eigen::Ref<const Vec>& x, Eigen::Ref<Vec> c, Eigen::Ref<Mat> C,
                          const double* targets) const;
  double distance_sq_at(const Eigen::Ref<const Vec>& x, const double* targets) const;

  int points() const { return static_cast<int>(point_index_.size()); }
  const std::vector<int>& point_index() const { return point_index_; }
  const RowMat& targets() const { return targets_; }
  const Mat& R() const { return R_; }
  const Mat& Q() const { return Q_; }
  const Vec& x_ref() const { return x_ref_; }
  double w() const { return w_; }
  double v() const { return v_; }
  double alpha() const { return alpha_; }
  double terminal_weight() const { return terminal_weight_; }

 private:
  double state_value(const Eigen::Ref<const Vec>& x, const double* targets) const;
  // Adds the state part's gradient and Hessian, scaled by `scale`.
  void state_expand(const Eigen::Ref<const Vec>& x, double scale, Eigen::Ref<Vec> cx, Eigen::Ref<Mat> Cxx,
                    const double* targets) const;

  int dx_, du_;
  std::vector<int> point_index_;
  RowMat targets_;  // (P, 3)
  Mat R_, Q_;
  Vec x_ref_;
  Vec Q_xref_;  // Q x_ref, so the gradient needs no temporary
  Vec q_diag_;
  bool has_q_;
  bool q_diagonal_ = false;
  double w_, v_, alpha_, terminal_weight_;
};

// An end-effector cost read against targets held elsewhere (P x 3,
// row-major, alive for the view's lifetime): what one solve plans with, so
// that the targets are the solve's argument instead of a copy of the whole
// cost, and a set_targets() on the cost during the solve changes nothing.
class RetargetedCost final : public Cost {
 public:
  RetargetedCost(const EndEffectorCost& base, const double* targets) : base_(base), targets_(targets) {}
  int dx() const override { return base_.dx(); }
  int du() const override { return base_.du(); }
  double stage(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u) const override {
    return base_.stage_at(x, u, targets_);
  }
  double terminal(const Eigen::Ref<const Vec>& x) const override { return base_.terminal_at(x, targets_); }
  void accumulate(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u, Eigen::Ref<Vec> c,
                  Eigen::Ref<Mat> H) const override {
    base_.accumulate_at(x, u, c, H, targets_);
  }
  void terminal_expand(const Eigen::Ref<const Vec>& x, Eigen::Ref<Vec> c, Eigen::Ref<Mat> C) const override {
    base_.terminal_expand_at(x, c, C, targets_);
  }

 private:
  const EndEffectorCost& base_;
  const double* targets_;
};

}  // namespace adaptmpc
