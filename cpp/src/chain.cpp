#include "adaptmpc/chain.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace adaptmpc {

namespace {

// q = a b (Hamilton product), quaternions (w, x, y, z).
void mul_quat(const double* a, const double* b, double* q) {
  const double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  const double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  const double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  const double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
  q[0] = w;
  q[1] = x;
  q[2] = y;
  q[3] = z;
}

// r = the rotation of q applied to v.
void rotate(const double* q, const double* v, double* r) {
  // r = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
  const double ux = q[1], uy = q[2], uz = q[3], w = q[0];
  const double cx = uy * v[2] - uz * v[1], cy = uz * v[0] - ux * v[2], cz = ux * v[1] - uy * v[0];
  r[0] = v[0] + 2.0 * (w * cx + uy * cz - uz * cy);
  r[1] = v[1] + 2.0 * (w * cy + uz * cx - ux * cz);
  r[2] = v[2] + 2.0 * (w * cz + ux * cy - uy * cx);
}

void normalize4(double* q) {
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (n > 0.0)
    for (int i = 0; i < 4; ++i) q[i] /= n;
}

}  // namespace

ChainKinematics::ChainKinematics(std::vector<ChainBody> bodies, std::vector<ChainJoint> joints,
                                 std::vector<ChainSite> sites, int nq)
    : bodies_(std::move(bodies)), joints_(std::move(joints)), sites_(std::move(sites)), nq_(nq) {
  const int B = static_cast<int>(bodies_.size());
  for (int b = 0; b < B; ++b)
    if (bodies_[static_cast<std::size_t>(b)].parent >= b || bodies_[static_cast<std::size_t>(b)].parent < -1)
      throw std::invalid_argument("ChainKinematics: a body's parent must come before it");
  // MuJoCo normalises the model's rotations and axes; a zero one has no direction.
  auto unit = [](double* v, int n, const char* what) {
    double sq = 0.0;
    for (int i = 0; i < n; ++i) sq += v[i] * v[i];
    if (!(sq > 1e-20) || !std::isfinite(sq))
      throw std::invalid_argument(std::string("ChainKinematics: ") + what + " must be finite and non-zero");
    const double norm = std::sqrt(sq);
    for (int i = 0; i < n; ++i) v[i] /= norm;
  };
  for (ChainBody& b : bodies_) unit(b.quat.data(), 4, "a body's rotation (body_quat)");
  int last = 0;
  for (ChainJoint& j : joints_) {
    if (j.body < 0 || j.body >= B) throw std::invalid_argument("ChainKinematics: a joint's body is out of range");
    if (j.body < last) throw std::invalid_argument("ChainKinematics: joints must be grouped by body");
    if (j.q_index < 0 || j.q_index >= nq) throw std::invalid_argument("ChainKinematics: a joint's q index is out of range");
    unit(j.axis.data(), 3, "a joint's axis (joint_axis)");
    last = j.body;
  }
  for (const ChainSite& s : sites_)
    if (s.body < 0 || s.body >= B) throw std::invalid_argument("ChainKinematics: a site's body is out of range");
  // Which joints move which site: those of the bodies on the site's chain.
  moves_.assign(sites_.size(), std::vector<char>(joints_.size(), 0));
  for (std::size_t s = 0; s < sites_.size(); ++s) {
    std::vector<char> on(static_cast<std::size_t>(B), 0);
    for (int b = sites_[s].body; b >= 0; b = bodies_[static_cast<std::size_t>(b)].parent) on[static_cast<std::size_t>(b)] = 1;
    for (std::size_t j = 0; j < joints_.size(); ++j) moves_[s][j] = on[static_cast<std::size_t>(joints_[j].body)];
  }
  xpos_.resize(3 * static_cast<std::size_t>(B));
  xquat_.resize(4 * static_cast<std::size_t>(B));
  anchor_.resize(3 * joints_.size());
  axis_.resize(3 * joints_.size());
}

void ChainKinematics::batch(const ConstStack& Q, const Stack& P, const Stack& J) {
  const int T = Q.count(), S = points();
  Q.expect("ChainKinematics Q", T, 1, nq_);
  P.expect("ChainKinematics P", T, 3 * S, 1);
  J.expect("ChainKinematics J", T, 3 * S, nq_);
  for (int t = 0; t < T; ++t) {
    const double* q = Q.data(t);
    std::size_t jn = 0;
    for (std::size_t b = 0; b < bodies_.size(); ++b) {
      const ChainBody& body = bodies_[b];
      double* xp = &xpos_[3 * b];
      double* xq = &xquat_[4 * b];
      if (body.parent < 0) {
        for (int i = 0; i < 3; ++i) xp[i] = body.pos[static_cast<std::size_t>(i)];
        for (int i = 0; i < 4; ++i) xq[i] = body.quat[static_cast<std::size_t>(i)];
      } else {
        const double* pp = &xpos_[3 * static_cast<std::size_t>(body.parent)];
        const double* pq = &xquat_[4 * static_cast<std::size_t>(body.parent)];
        double off[3];
        rotate(pq, body.pos.data(), off);
        for (int i = 0; i < 3; ++i) xp[i] = pp[i] + off[i];
        mul_quat(pq, body.quat.data(), xq);
      }
      for (; jn < joints_.size() && joints_[jn].body == static_cast<int>(b); ++jn) {
        const ChainJoint& j = joints_[jn];
        double* an = &anchor_[3 * jn];
        double* ax = &axis_[3 * jn];
        double r[3];
        rotate(xq, j.pos.data(), r);
        for (int i = 0; i < 3; ++i) an[i] = r[i] + xp[i];
        rotate(xq, j.axis.data(), ax);
        const double angle = q[j.q_index] - j.q0;
        if (j.hinge) {
          const double s = std::sin(0.5 * angle), c = std::cos(0.5 * angle);
          const double local[4] = {c, s * j.axis[0], s * j.axis[1], s * j.axis[2]};
          double nq[4];
          mul_quat(xq, local, nq);
          for (int i = 0; i < 4; ++i) xq[i] = nq[i];
          // the frame turns about the anchor: its origin moves with it
          rotate(xq, j.pos.data(), r);
          for (int i = 0; i < 3; ++i) xp[i] = an[i] - r[i];
        } else {
          for (int i = 0; i < 3; ++i) xp[i] += ax[i] * angle;
        }
      }
      normalize4(xq);
    }
    double* Pt = P.data(t);
    auto Jt = J[t];
    Jt.setZero();
    for (int s = 0; s < S; ++s) {
      const ChainSite& site = sites_[static_cast<std::size_t>(s)];
      double r[3];
      rotate(&xquat_[4 * static_cast<std::size_t>(site.body)], site.pos.data(), r);
      const double* bp = &xpos_[3 * static_cast<std::size_t>(site.body)];
      for (int i = 0; i < 3; ++i) Pt[3 * s + i] = bp[i] + r[i];
      for (std::size_t jn2 = 0; jn2 < joints_.size(); ++jn2) {
        if (!moves_[static_cast<std::size_t>(s)][jn2]) continue;
        const ChainJoint& j = joints_[jn2];
        const double* a = &axis_[3 * jn2];
        double c[3];
        if (j.hinge) {
          const double* o = &anchor_[3 * jn2];
          const double l0 = Pt[3 * s] - o[0], l1 = Pt[3 * s + 1] - o[1], l2 = Pt[3 * s + 2] - o[2];
          c[0] = a[1] * l2 - a[2] * l1;
          c[1] = a[2] * l0 - a[0] * l2;
          c[2] = a[0] * l1 - a[1] * l0;
        } else {
          c[0] = a[0];
          c[1] = a[1];
          c[2] = a[2];
        }
        for (int i = 0; i < 3; ++i) Jt(3 * s + i, j.q_index) += c[i];
      }
    }
  }
}

}  // namespace adaptmpc
