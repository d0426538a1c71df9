// Binding of the LQR backward pass.
#include "adaptmpc/lqr.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

void register_lqr(py::module_& m) {
  m.def(
      "lqr_backward",
      [](Array F, Array f, Array C, Array c, double gamma, double reg) {
        expect_ndim(F, "F", "(T, dX, dX+dU)", 3);
        const py::ssize_t T = F.shape(0), dx = F.shape(1), n = F.shape(2), du = n - dx;
        if (T < 1 || dx < 1 || du < 1) {
          throw py::value_error("F must have shape (T, dX, dX+dU) with T, dX, dU >= 1, got " +
                                shape_string(F));
        }
        expect_shape(f, "f", "(T, dX)", {T, dx});
        expect_shape(C, "C", "(T, dX+dU, dX+dU)", {T, n, n});
        expect_shape(c, "c", "(T, dX+dU)", {T, n});
        expect_finite(F, "F");
        expect_finite(f, "f");
        expect_finite(C, "C");
        expect_finite(c, "c");
        if (!(gamma > 0.0 && gamma <= 1.0)) {
          throw py::value_error("gamma must be in (0, 1], got " + std::to_string(gamma));
        }
        expect_nonneg(reg, "reg");
        Array K = new_array({T, du, dx}), k = new_array({T, du}), Quu = new_array({T, du, du}),
              Vxx = new_array({T, dx, dx}), Vx = new_array({T, dx});
        const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), dui = static_cast<int>(du);
        const int ni = dxi + dui;
        const LQRProblem prob{ConstStack(F.data(), Ti, dxi, ni), ConstStack(f.data(), Ti, dxi, 1),
                              ConstStack(C.data(), Ti, ni, ni), ConstStack(c.data(), Ti, ni, 1)};
        const LQRSolutionView out{Stack(K.mutable_data(), Ti, dui, dxi), Stack(k.mutable_data(), Ti, dui, 1),
                                  Stack(Quu.mutable_data(), Ti, dui, dui), Stack(Vxx.mutable_data(), Ti, dxi, dxi),
                                  Stack(Vx.mutable_data(), Ti, dxi, 1)};
        double used = 0.0;
        {
          py::gil_scoped_release release;
          // A workspace of this call's size (its allocation is a few
          // microseconds against the pass's ~100): a free function keeps no
          // state between calls.
          LQRBackward solver(Ti, dxi, dui);
          used = solver.run(prob, out, gamma, reg);
        }
        return py::make_tuple(K, k, Quu, Vxx, Vx, used);
      },
      py::arg("F"), py::arg("f"), py::arg("C"), py::arg("c"), py::arg("gamma") = 1.0,
      py::arg("reg") = 0.0,
      "Discounted finite-horizon LQR backward pass; returns (K, k, Quu, Vxx, Vx, reg).");
  m.attr("REG_MIN") = kRegularisation.min;
  m.attr("REG_FACTOR") = kRegularisation.factor;
  m.attr("REG_MAX") = kRegularisation.max;
}

}  // namespace adaptmpc::bind
