// Binding of the LQR backward pass.
#include <array>
#include <memory>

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
        const LQRProblem prob{static_cast<int>(T), static_cast<int>(dx), static_cast<int>(du),
                              F.data(), f.data(), C.data(), c.data()};
        const LQRSolutionView out{K.mutable_data(), k.mutable_data(), Quu.mutable_data(),
                                  Vxx.mutable_data(), Vx.mutable_data()};
        double used = 0.0;
        {
          py::gil_scoped_release release;
          // One workspace per thread, rebuilt only when the problem size changes.
          thread_local std::unique_ptr<LQRBackward> solver;
          thread_local std::array<int, 3> size{0, 0, 0};
          if (!solver || size != std::array<int, 3>{prob.T, prob.dx, prob.du}) {
            solver = std::make_unique<LQRBackward>(prob.T, prob.dx, prob.du);
            size = {prob.T, prob.dx, prob.du};
          }
          used = solver->run(prob, out, gamma, reg);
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
