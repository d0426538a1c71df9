// Forward kinematics of a kinematic chain of hinge and slide joints, as
// MuJoCo computes it for the bodies between the world and the points of
// interest (a body's frame is its parent's moved by the body's offset and
// rotation, then by each of its joints about or along the joint's axis
// through the joint's anchor), and the points' Jacobians from the joints'
// world axes and anchors. The model's numbers are read from a MuJoCo model
// once (adaptmpc.envs.env.ArmKinematics); a batch of configurations is one
// call, without MuJoCo's per-call set-up.
#pragma once

#include <array>
#include <vector>

#include "adaptmpc/types.hpp"

namespace adaptmpc {

struct ChainBody {
  int parent;  // index of the parent in the chain's bodies, -1: the world
  std::array<double, 3> pos;
  std::array<double, 4> quat;  // (w, x, y, z)
};

struct ChainJoint {
  int body;     // in the chain's bodies; a body's joints in MuJoCo's order
  int q_index;  // which entry of q moves it
  bool hinge;   // else a slide joint
  std::array<double, 3> pos, axis;
  double q0;    // the reference configuration (MuJoCo's qpos0)
};

struct ChainSite {
  int body;
  std::array<double, 3> pos;
};

class ChainKinematics {
 public:
  // Bodies in an order where each parent precedes its children; joints
  // grouped by body in that order; rotations and axes non-zero (normalised
  // here, as MuJoCo does). Throws std::invalid_argument otherwise. The
  // results of batch are not finite only for configurations so large that
  // a slide joint's offset overflows; the caller checks them.
  ChainKinematics(std::vector<ChainBody> bodies, std::vector<ChainJoint> joints, std::vector<ChainSite> sites,
                  int nq);
  int nq() const { return nq_; }
  int points() const { return static_cast<int>(sites_.size()); }

  // The sites' positions P (T of 3S x 1) and their Jacobians J (T of 3S x nq)
  // at the T configurations Q (T of 1 x nq).
  void batch(const ConstStack& Q, const Stack& P, const Stack& J);

 private:
  std::vector<ChainBody> bodies_;
  std::vector<ChainJoint> joints_;
  std::vector<ChainSite> sites_;
  int nq_;
  std::vector<std::vector<char>> moves_;  // moves_[s][j]: joint j is on site s's chain
  std::vector<double> xpos_, xquat_, anchor_, axis_;  // per body (3, 4) and per joint (3, 3)
};

}  // namespace adaptmpc
