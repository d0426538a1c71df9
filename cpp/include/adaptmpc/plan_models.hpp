// What the controller does to the local model before planning, in one call
// each instead of a loop of small NumPy operations per plan step: the
// nominal rolled out under a model (or a stack of models), the prior's
// linearisation along it turned into the plan's models, and the points'
// rows of the plan's models from the arm's kinematics. Allocation-free.
#pragma once

#include <vector>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// X[0] = x0, X[t+1] = F_t [X[t]; U[t]] + f_t for t < T; X holds T + 1 states
// (F, f stacks of T or repeated). Returns false (X partly written) when a
// state is not finite.
bool rollout(const Eigen::Ref<const Vec>& x0, const ConstStack& F, const ConstStack& f, const ConstStack& U,
             const Stack& X);

// The plan's models from one local model (Fxu, fc) and the prior's
// linearisation (fk, Jk) at the T contexts (X[t], U[t]) of the nominal:
//   F_t = Fxu + (J_t - J_0),  f_t = fc + (c_t - c_0),  c_t = fk_t - J_t [X[t]; U[t]].
// Returns false when a model is not finite (the terms overflow).
bool shift_along(const CRowMap& Fxu, const Eigen::Ref<const Vec>& fc, const ConstStack& fk, const ConstStack& Jk,
                 const ConstStack& X, const ConstStack& U, const Stack& F, const Stack& f);

// Where the joints and the points sit in the state: [q (nq), dq (nq)] at
// q0, dq0; points (3P) at p0 and their velocities at v0.
struct StateLayoutView {
  int q0, dq0, nq, p0, v0, np;
};

// The points' rows of the plan's models (F, f: stacks of T, written in
// place) from the kinematics at the nominal's next configurations q_n
// (Qn: T of 1 x nq): with P_t = FK(q_n) and J_t its Jacobian (T of np x nq),
//   p' = P_t + J_t (q' - q_n),  v' = J_t dq',
// both through the model's own rows for q' and dq'.
void kinematic_rows(const StateLayoutView& layout, const ConstStack& Qn, const ConstStack& P, const ConstStack& J,
                    const Stack& F, const Stack& f);

}  // namespace adaptmpc
