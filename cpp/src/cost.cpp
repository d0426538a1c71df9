#include "adaptmpc/cost.hpp"

#include <cmath>
#include <utility>

namespace adaptmpc {

EndEffectorCost::EndEffectorCost(int dx, int du, std::vector<int> point_index,
                                 const RowMat& targets, const Mat& R, double w, double v,
                                 double alpha, const Mat& Q, const Vec& x_ref,
                                 double terminal_weight)
    : dx_(dx), du_(du), point_index_(std::move(point_index)), targets_(targets), R_(R), Q_(Q),
      x_ref_(x_ref), has_q_(Q.size() > 0 && !Q.isZero(0.0)), w_(w), v_(v), alpha_(alpha),
      terminal_weight_(terminal_weight) {
  Q_xref_ = has_q_ ? Vec(Q_ * x_ref_) : Vec::Zero(dx_);
  // A diagonal Q (the usual velocity penalty) takes an O(dX) path.
  q_diagonal_ = has_q_ && Mat(Q_.diagonal().asDiagonal()) == Q_;
  q_diag_ = Q_.diagonal();
}

void EndEffectorCost::set_targets(const RowMat& targets) { targets_ = targets; }

double EndEffectorCost::distance_sq_at(const Eigen::Ref<const Vec>& x, const double* targets) const {
  double d2 = 0.0;
  for (std::size_t j = 0; j < point_index_.size(); ++j) {
    for (int a = 0; a < 3; ++a) {
      const double e = x[point_index_[j] + a] - targets[3 * j + static_cast<std::size_t>(a)];
      d2 += e * e;
    }
  }
  return d2;
}

double EndEffectorCost::state_value(const Eigen::Ref<const Vec>& x, const double* targets) const {
  const double d2 = distance_sq_at(x, targets);
  double value = w_ * d2 + v_ * std::log(d2 + alpha_);
  if (q_diagonal_) {
    double quad = 0.0;
    for (int i = 0; i < dx_; ++i) {
      const double e = x[i] - x_ref_[i];
      quad += q_diag_[i] * e * e;
    }
    value += 0.5 * quad;
  } else if (has_q_) {
    // (x - x_ref)^T Q (x - x_ref) = x^T Q x - 2 x^T Q x_ref + x_ref^T Q x_ref,
    // column by column (contiguous in the column-major Q), no temporary.
    double quad = 0.0;
    for (int j = 0; j < dx_; ++j) {
      const double* col = Q_.data() + static_cast<std::ptrdiff_t>(j) * dx_;
      double s = 0.0;
      for (int i = 0; i < dx_; ++i) s += col[i] * (x[i] - x_ref_[i]);
      quad += (x[j] - x_ref_[j]) * s;
    }
    value += 0.5 * quad;
  }
  return value;
}

void EndEffectorCost::state_expand(const Eigen::Ref<const Vec>& x, double scale, Eigen::Ref<Vec> cx,
                                   Eigen::Ref<Mat> Cxx, const double* targets) const {
  const double d2 = distance_sq_at(x, targets);
  const double s = d2 + alpha_;
  const double a = 2.0 * (w_ + v_ / s);
  const double lambda_e = std::max(0.0, 2.0 * w_ + 2.0 * v_ * (alpha_ - d2) / (s * s));
  const double b = d2 > 0.0 ? (lambda_e - a) / d2 : 0.0;
  const int P = static_cast<int>(point_index_.size());
  for (int j = 0; j < P; ++j) {
    for (int r = 0; r < 3; ++r) {
      const int ir = point_index_[j] + r;
      const double er = x[ir] - targets[3 * j + r];
      cx[ir] += scale * a * er;
      for (int k = 0; k < P; ++k) {
        for (int c = 0; c < 3; ++c) {
          const int ic = point_index_[k] + c;
          const double ec = x[ic] - targets[3 * k + c];
          Cxx(ir, ic) += scale * (b * er * ec + (ir == ic ? a : 0.0));
        }
      }
    }
  }
  if (q_diagonal_) {
    for (int i = 0; i < dx_; ++i) {
      cx[i] += scale * q_diag_[i] * (x[i] - x_ref_[i]);
      Cxx(i, i) += scale * q_diag_[i];
    }
  } else if (has_q_) {
    cx.noalias() += scale * (Q_ * x);
    cx -= scale * Q_xref_;
    Cxx += scale * Q_;
  }
}

double EndEffectorCost::stage_at(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                                 const double* targets) const {
  double quad = 0.0;
  for (int i = 0; i < du_; ++i)
    for (int j = 0; j < du_; ++j) quad += u[i] * R_(i, j) * u[j];
  return state_value(x, targets) + 0.5 * quad;
}

double EndEffectorCost::terminal_at(const Eigen::Ref<const Vec>& x, const double* targets) const {
  return terminal_weight_ == 0.0 ? 0.0 : terminal_weight_ * state_value(x, targets);
}

void EndEffectorCost::accumulate_at(const Eigen::Ref<const Vec>& x, const Eigen::Ref<const Vec>& u,
                                    Eigen::Ref<Vec> c, Eigen::Ref<Mat> H, const double* targets) const {
  c.setZero();
  state_expand(x, 1.0, c.head(dx_), H.topLeftCorner(dx_, dx_), targets);
  c.tail(du_).noalias() = R_ * u;
  H.bottomRightCorner(du_, du_) += R_;
}

void EndEffectorCost::terminal_expand_at(const Eigen::Ref<const Vec>& x, Eigen::Ref<Vec> c, Eigen::Ref<Mat> C,
                                         const double* targets) const {
  c.setZero();
  C.setZero();
  if (terminal_weight_ != 0.0) state_expand(x, terminal_weight_, c, C, targets);
}

}  // namespace adaptmpc
