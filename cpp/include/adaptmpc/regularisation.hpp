// The one Levenberg-Marquardt schedule of the core, for the value added to
// the diagonal of Quu by the LQR backward pass and the iLQR solver: raised to
// max(min, factor * reg) when a Cholesky factorisation (or, in iLQR, a line
// search) fails, lowered to reg / factor after an accepted iLQR step (to 0
// below min); a pass gives up when reg would exceed max.
#pragma once

#include <algorithm>

namespace adaptmpc {

struct Regularisation {
  double min = 1e-6;
  double factor = 10.0;
  double max = 1e10;

  double raised(double reg) const { return std::max(min, reg * factor); }
  double lowered(double reg) const {
    reg /= factor;
    return reg < min ? 0.0 : reg;
  }
  bool exhausted(double reg) const { return reg > max; }
};

inline constexpr Regularisation kRegularisation{};

}  // namespace adaptmpc
