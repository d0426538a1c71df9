// The network prior's dynamics model evaluated in the core: a two-hidden-
// layer perceptron whose outputs are the accelerations of the positions,
// integrated over one control step, and its Jacobian with respect to the
// current (x, u) in closed form. The weights are a trained network's
// (adaptmpc.priors.dynamics_net.DynamicsNet, read from its TorchScript file
// once); the Python layer's torch module is its reference. One object per
// network, sized once; linearize() allocates nothing.
#pragma once

#include <string>
#include <vector>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

enum class Activation : int { kReLU = 0, kSiLU = 1, kTanh = 2 };

struct MLPWeights {
  int dx, du;
  bool context;  // inputs (x_prev, u_prev, x, u) instead of (x, u)
  Activation activation;
  Mat W1, W2, W3;  // (H1, n_in), (H2, H1), (n_acc, H2)
  Vec b1, b2, b3;
  Vec in_mean, in_std;    // (n_in)
  Vec acc_mean, acc_std;  // (n_acc)
  // x' = base [x; u] + gain a: the integration of the accelerations a over
  // one control step (dx x (dx+du) and dx x n_acc).
  Mat base, gain;
};

class DynamicsMLP {
 public:
  // Checks the sizes (std::invalid_argument naming what does not fit).
  explicit DynamicsMLP(MLPWeights w);

  int dx() const { return w_.dx; }
  int du() const { return w_.du; }
  int n_in() const { return n_in_; }

  // f (T of dx x 1) and J = d f / d [x; u] (T of dx x (dx+du)) at the T
  // contexts (x_prev[t], u_prev[t], x[t], u[t]); x_prev, u_prev are read
  // only by a contextual network. The contexts are batched through each
  // layer (one product per layer for all of them). The buffers grow to the
  // largest T seen and are kept: a control loop's calls allocate nothing.
  void linearize(const ConstStack& x_prev, const ConstStack& u_prev, const ConstStack& x, const ConstStack& u,
                 const Stack& f, const Stack& J);

  // A control step's models per plan step (adaptmpc.controllers.stages.AlongPlan)
  // in one call: the nominal rolled out from x under the local model (Fxu,
  // fc) with the warm start U (H of 1 x du), the network linearised at its
  // contexts (the first, (x_prev, u_prev, x, U[0]), given as f0, J0), and
  // F_t = Fxu + (J_t - J_0), f_t = fc + (c_t - c_0) into F, f (stacks of H).
  // Returns false (F, f unspecified) when the nominal, the network along
  // it or the models are not finite.
  bool along_plan(const Eigen::Ref<const Vec>& x, const ConstStack& U, const CRowMap& Fxu,
                  const Eigen::Ref<const Vec>& fc, const Eigen::Ref<const Vec>& f0, const CRowMap& J0, const Stack& F,
                  const Stack& f);

 private:
  MLPWeights w_;
  int n_in_, h1_, h2_, n_acc_, off_;
  Mat w1_;   // W1's columns of the current (x, u) over their input scale: (H1, dx+du)
  Mat a3_;   // acc_std * W3: (n_acc, H2)
  std::vector<int> gain_row_;     // for each state row, its acceleration (-1: none)
  std::vector<double> gain_val_;  // and the gain
  void size_for(int T);
  std::vector<double> X_, Xp_, Up_, fk_, Jk_;  // along_plan's nominal, contexts and linearisation
  int capacity_ = 0;
  // Column-major, one column (or block of n_acc rows) per context.
  Mat Z_, Z1_, H1_, G1_, Z2_, H2_, G2_, A_;  // (n_in, T), (H1, T), ..., (n_acc, T)
  Mat M3_, M2_;  // (T n_acc, H2), (T n_acc, H1): the contexts' blocks stacked
  Mat DAt_;      // (dx+du, T n_acc): the Jacobians of the accelerations, a column each
  Mat w1t_;      // w1^T
  RowMat base_;  // the integration's base, row-major
};

}  // namespace adaptmpc
