#include "adaptmpc/plan_models.hpp"

#include <cmath>
#include <stdexcept>

namespace adaptmpc {

bool rollout(const Eigen::Ref<const Vec>& x0, const ConstStack& F, const ConstStack& f, const ConstStack& U,
             const Stack& X) {
  const int T = U.count(), dx = static_cast<int>(x0.size()), du = U.cols();
  F.expect("rollout F", T, dx, dx + du);
  f.expect("rollout f", T, dx, 1);
  X.expect("rollout X", T + 1, 1, dx);
  X[0] = x0.transpose();
  for (int t = 0; t < T; ++t) {
    const auto Ft = F[t];
    const CVecMap xt(X.data(t), dx), ut(U.data(t), du);
    VecMap next(X.data(t + 1), dx);
    next.noalias() = Ft.leftCols(dx) * xt;
    next.noalias() += Ft.rightCols(du) * ut;
    next += CVecMap(f.data(t), dx);
    if (!next.allFinite()) return false;
  }
  return true;
}

bool shift_along(const CRowMap& Fxu, const Eigen::Ref<const Vec>& fc, const ConstStack& fk, const ConstStack& Jk,
                 const ConstStack& X, const ConstStack& U, const Stack& F, const Stack& f) {
  const int T = X.count(), dx = static_cast<int>(Fxu.rows()), n = static_cast<int>(Fxu.cols()), du = n - dx;
  fk.expect("shift_along fk", T, dx, 1);
  Jk.expect("shift_along J", T, dx, n);
  X.expect("shift_along X", T, 1, dx);
  U.expect("shift_along U", T, 1, du);
  F.expect("shift_along F", T, dx, n);
  f.expect("shift_along f", T, dx, 1);
  const auto J0 = Jk[0];
  // c_t = f_t - J_t [x_t; u_t]; f_t = fc + (c_t - c_0). c_0 is kept in f's
  // first row until the last step, which then writes fc + (c_0 - c_0).
  double* c0 = f.data(0);
  for (int t = T - 1; t >= 0; --t) {
    if (t == T - 1)  // c_0 first
      for (int i = 0; i < dx; ++i) {
        const auto J0i = J0.row(i);
        c0[i] = fk.data(0)[i] - (J0i.head(dx).dot(CVecMap(X.data(0), dx)) + J0i.tail(du).dot(CVecMap(U.data(0), du)));
      }
    const auto Jt = Jk[t];
    const CVecMap xt(X.data(t), dx), ut(U.data(t), du), ft(fk.data(t), dx);
    double* out = f.data(t);
    for (int i = 0; i < dx; ++i) {
      const double c = ft[i] - (Jt.row(i).head(dx).dot(xt) + Jt.row(i).tail(du).dot(ut));
      out[i] = fc[i] + (c - c0[i]);
    }
    F[t] = Fxu + (Jt - J0);
  }
  bool finite = true;
  for (int t = 0; t < T; ++t) finite = finite && F[t].allFinite() && f[t].allFinite();
  return finite;
}

void kinematic_rows(const StateLayoutView& L, const ConstStack& Qn, const ConstStack& P, const ConstStack& J,
                    const Stack& F, const Stack& f) {
  const int T = F.count(), n = F.cols();
  Qn.expect("kinematic_rows q_n", T, 1, L.nq);
  P.expect("kinematic_rows P", T, L.np, 1);
  J.expect("kinematic_rows J", T, L.np, L.nq);
  f.expect("kinematic_rows f", T, F.rows(), 1);
  for (int t = 0; t < T; ++t) {
    auto Ft = F[t];
    double* ft = f.data(t);
    const auto Jt = J[t];
    const CVecMap qn(Qn.data(t), L.nq);
    const CVecMap Pt(P.data(t), L.np);
    // The model's own rows for q' and dq' (read before any row is written:
    // the layout's slices do not overlap).
    const auto Fq = Ft.middleRows(L.q0, L.nq);
    const auto Fdq = Ft.middleRows(L.dq0, L.nq);
    for (int i = 0; i < L.np; ++i) {
      // p'_i = P_i - J_i q_n + J_i (Fq z + f_q),  v'_i = J_i (Fdq z + f_dq)
      double jq = 0.0, jf_q = 0.0, jf_dq = 0.0;
      for (int k = 0; k < L.nq; ++k) {
        jq += Jt(i, k) * qn[k];
        jf_q += Jt(i, k) * ft[L.q0 + k];
        jf_dq += Jt(i, k) * ft[L.dq0 + k];
      }
      const double off_p = Pt[i] - jq;
      // the rows as sums of the model's rows (contiguous: they vectorise)
      double* rp = &Ft(L.p0 + i, 0);
      double* rv = &Ft(L.v0 + i, 0);
      for (int j = 0; j < n; ++j) rp[j] = rv[j] = 0.0;
      for (int k = 0; k < L.nq; ++k) {
        const double a = Jt(i, k);
        const double* fq = &Fq(k, 0);
        const double* fdq = &Fdq(k, 0);
        for (int j = 0; j < n; ++j) {
          rp[j] += a * fq[j];
          rv[j] += a * fdq[j];
        }
      }
      ft[L.p0 + i] = off_p + jf_q;
      ft[L.v0 + i] = jf_dq;
    }
  }
}

}  // namespace adaptmpc
