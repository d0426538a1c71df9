// Bindings of the iLQR solver and its box-QP.
#include <pybind11/stl.h>

#include <Eigen/Cholesky>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>

#include "adaptmpc/ilqr.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

// One solver per Python object, and the targets of the solve in progress.
// A solve releases the GIL, so two threads may each run their own solver at
// once; one solver is one buffer of plans, and a second solve on it while
// one runs is refused (RuntimeError) rather than queued behind a lock, so a
// control loop never waits on something it did not ask for.
struct ILQRHolder {
  std::unique_ptr<ILQR> solver;
  RowMat targets;
  std::atomic<bool> busy{false};
};

// The checks of a solve's arguments, then the solve with the GIL released
// (the holder marked busy). Throws what the checks find.
ILQRStatus checked_solve(ILQRHolder& h, const Array& x0, const Array& F, const Array& f, const EndEffectorCost& cost,
                         const Array& u_init, const std::optional<Array>& targets) {
  ILQR& s = *h.solver;
  const py::ssize_t T = s.T(), dx = s.dx(), du = s.du(), n = dx + du;
  if (cost.dx() != dx || cost.du() != du)
    throw py::value_error("cost has (dx, du) = (" + std::to_string(cost.dx()) + ", " + std::to_string(cost.du()) +
                          "), the solver (" + std::to_string(dx) + ", " + std::to_string(du) + ")");
  checked_vec(x0, "x0", "(dX,)", dx);
  // One model for every step (F (dX, dX+dU), f (dX,)), or a stack of T.
  if (F.ndim() != 2 && F.ndim() != 3)
    throw py::value_error("F must be one model (dX, dX+dU) = (" + std::to_string(dx) + ", " + std::to_string(n) +
                          ") or a stack of T (T, dX, dX+dU) = (" + std::to_string(T) + ", " + std::to_string(dx) +
                          ", " + std::to_string(n) + "), got " + shape_string(F));
  const bool invariant = F.ndim() == 2;
  if (invariant) {
    expect_shape(F, "F", "(dX, dX+dU) or (T, dX, dX+dU)", {dx, n});
    expect_shape(f, "f", "(dX,), as F is one model", {dx});
  } else {
    expect_shape(F, "F", "(T, dX, dX+dU)", {T, dx, n});
    expect_shape(f, "f", "(T, dX)", {T, dx});
  }
  expect_shape(u_init, "u_init", "(T, dU)", {T, du});
  expect_finite(F, "F");
  expect_finite(f, "f");
  expect_finite(u_init, "u_init");
  // The solve's targets, copied (P x 3 numbers) while the GIL is held: a
  // set_targets() on the cost from another thread cannot reach the solve.
  const py::ssize_t P = static_cast<py::ssize_t>(cost.points());
  if (targets) {
    h.targets = checked_targets(*targets, P);
  } else {
    h.targets = cost.targets();
  }
  py::gil_scoped_release release;
  const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), ni = static_cast<int>(n);
  const ILQRDynamics dyn{ConstStack(F.data(), Ti, dxi, ni, invariant), ConstStack(f.data(), Ti, dxi, 1, invariant)};
  const RetargetedCost planned(cost, h.targets.data());
  return s.solve(vec_map(x0), dyn, planned, ConstStack(u_init.data(), Ti, 1, static_cast<int>(du)));
}

}  // namespace

void register_ilqr(py::module_& m) {
  m.def(
      "box_qp",
      [](Array H, Array g, Array lo, Array hi, Array x0) {
        expect_ndim(g, "g", "(n,)", 1);
        const py::ssize_t n = g.shape(0);
        if (n < 1) throw py::value_error("g must have at least one entry");
        expect_shape(H, "H", "(n, n)", {n, n});
        expect_finite(H, "H");
        expect_symmetric(H, "H");
        checked_vec(g, "g", "(n,)", n);
        expect_shape(lo, "lower", "(n,)", {n});
        expect_shape(hi, "upper", "(n,)", {n});
        checked_vec(x0, "x0", "(n,)", n);
        const CVecMap l = vec_map(lo), u = vec_map(hi);
        // An infinite bound leaves its side free (lower -inf, upper +inf); a
        // lower bound of +inf or an upper one of -inf admits no x at all.
        constexpr double inf = std::numeric_limits<double>::infinity();
        for (py::ssize_t i = 0; i < n; ++i) {
          if (l[i] == inf)
            throw py::value_error("lower must be < +inf in every coordinate (a lower bound of +inf admits no x; "
                                  "-inf leaves that side free), got lower[" + std::to_string(i) + "] = inf");
          if (u[i] == -inf)
            throw py::value_error("upper must be > -inf in every coordinate (an upper bound of -inf admits no x; "
                                  "+inf leaves that side free), got upper[" + std::to_string(i) + "] = -inf");
        }
        if ((l.array().isNaN()).any() || (u.array().isNaN()).any() || !(l.array() <= u.array()).all())
          throw py::value_error("lower and upper must be ordered, lower <= upper (infinite allowed)");
        Vec x = vec_map(x0);
        std::vector<bool> free(static_cast<std::size_t>(n));
        BoxQPStatus status;
        {
          py::gil_scoped_release release;
          BoxQP qp(static_cast<int>(n), 1);
          status = qp.solve(Eigen::Map<const Mat>(H.data(), n, n), vec_map(g), l, u, x);
          for (py::ssize_t i = 0; i < n; ++i) free[static_cast<std::size_t>(i)] = qp.is_free(static_cast<int>(i));
        }
        return py::make_tuple(to_array(x), static_cast<int>(status), free);
      },
      py::arg("H"), py::arg("g"), py::arg("lower"), py::arg("upper"), py::arg("x0"),
      "Projected-Newton box-QP; returns (x, status, free).");

  py::class_<ILQRHolder>(m, "ILQR", py::module_local())
      .def(py::init([](int T, int dx, int du, std::optional<Array> u_min,
                       std::optional<Array> u_max, double gamma, int max_iter, double tol,
                       double reg_init, int line_search_steps, double armijo) {
             if (T < 1 || dx < 1 || du < 1)
               throw py::value_error("horizon, dx and du must all be >= 1");
             if (u_min.has_value() != u_max.has_value())
               throw py::value_error("u_min and u_max must be given together");
             std::optional<Vec> lo, hi;
             if (u_min) {
               lo = vec_map(checked_vec(*u_min, "u_min", "(dU,)", du));
               hi = vec_map(checked_vec(*u_max, "u_max", "(dU,)", du));
               if (!(lo->array() < hi->array()).all())
                 throw py::value_error("u_min must be < u_max in every coordinate");
             }
             if (!(gamma > 0.0 && gamma <= 1.0))
               throw py::value_error("gamma must be in (0, 1], got " + std::to_string(gamma));
             if (max_iter < 1) throw py::value_error("max_iter must be >= 1");
             expect_nonneg(tol, "tol");
             expect_nonneg(reg_init, "reg_init");
             if (line_search_steps < 1) throw py::value_error("line_search_steps must be >= 1");
             if (!(armijo >= 0.0 && armijo < 1.0)) throw py::value_error("armijo must be in [0, 1)");
             ILQROptions o;
             o.gamma = gamma;
             o.max_iter = max_iter;
             o.tol = tol;
             o.reg_init = reg_init;
             o.line_search_steps = line_search_steps;
             o.armijo = armijo;
             auto h = std::make_unique<ILQRHolder>();
             h->solver = std::make_unique<ILQR>(T, dx, du, std::move(lo), std::move(hi), o);
             return h;
           }),
           py::arg("horizon"), py::arg("dx"), py::arg("du"), py::arg("u_min") = py::none(),
           py::arg("u_max") = py::none(), py::arg("gamma") = 1.0, py::arg("max_iter") = 20,
           py::arg("tol") = 1e-4, py::arg("reg_init") = 0.0, py::arg("line_search_steps") = 10,
           py::arg("armijo") = 1e-4)
      .def_property_readonly("horizon", [](const ILQRHolder& h) { return h.solver->T(); })
      .def_property_readonly("dx", [](const ILQRHolder& h) { return h.solver->dx(); })
      .def_property_readonly("du", [](const ILQRHolder& h) { return h.solver->du(); })
      .def_property_readonly("gamma", [](const ILQRHolder& h) { return h.solver->options().gamma; })
      .def_property_readonly("max_iter", [](const ILQRHolder& h) { return h.solver->options().max_iter; })
      .def_property_readonly("tol", [](const ILQRHolder& h) { return h.solver->options().tol; })
      .def_property_readonly("u_min", [](const ILQRHolder& h) -> py::object {
        if (!h.solver->bounded()) return py::none();
        return to_array(h.solver->u_min());
      })
      .def_property_readonly("u_max", [](const ILQRHolder& h) -> py::object {
        if (!h.solver->bounded()) return py::none();
        return to_array(h.solver->u_max());
      })
      .def("solve",
           [](ILQRHolder& h, Array x0, Array F, Array f, const EndEffectorCost& cost, Array u_init,
              std::optional<Array> targets) {
             ILQR& s = *h.solver;
             const py::ssize_t T = s.T(), dx = s.dx(), du = s.du();
             BusyGuard busy(h.busy, "ILQR");
             const ILQRStatus status = checked_solve(h, x0, F, f, cost, u_init, targets);
             Array X = new_array({T + 1, dx}), U = new_array({T, du}), K = new_array({T, du, dx}),
                   k = new_array({T, du}), Quu = new_array({T, du, du});
             RowMap(X.mutable_data(), T + 1, dx) = s.X();
             RowMap(U.mutable_data(), T, du) = s.U();
             RowMap(k.mutable_data(), T, du) = s.k();
             for (py::ssize_t t = 0; t < T; ++t) {
               RowMap(K.mutable_data() + t * du * dx, du, dx) = s.K()[static_cast<std::size_t>(t)];
               RowMap(Quu.mutable_data() + t * du * du, du, du) = s.Quu()[static_cast<std::size_t>(t)];
             }
             return py::make_tuple(X, U, K, k, Quu, s.costs(), s.iterations(), static_cast<int>(status), s.reg());
           },
           py::arg("x0"), py::arg("F"), py::arg("f"), py::arg("cost"), py::arg("u_init"),
           py::arg("targets") = py::none(),
           "Runs iLQR against the cost's targets or the (P, 3) targets given; returns (X, U, K, k, Quu, costs, "
           "iterations, status, reg).")
      .def("solve_step",
           [](ILQRHolder& h, Array x0, Array F, Array f, const EndEffectorCost& cost, Array u_init) {
             ILQR& s = *h.solver;
             const py::ssize_t T = s.T(), du = s.du();
             BusyGuard busy(h.busy, "ILQR");
             const ILQRStatus status = checked_solve(h, x0, F, f, cost, u_init, std::nullopt);
             Array U = new_array({T, du});
             RowMap(U.mutable_data(), T, du) = s.U();
             return py::make_tuple(U, to_array(Mat(s.Quu()[0])), static_cast<int>(status));
           },
           py::arg("x0"), py::arg("F"), py::arg("f"), py::arg("cost"), py::arg("u_init"),
           "A control step's solve, only what the controller reads: (U, Quu[0], status).");

  m.def(
      "exploration_draw",
      [](Array Quu, Array z, double scale) -> py::object {
        expect_ndim(Quu, "Quu", "(n, n)", 2);
        const py::ssize_t n = Quu.shape(0);
        expect_shape(Quu, "Quu", "(n, n)", {n, n});
        expect_finite_symmetric(Quu, "Quu");
        checked_vec(z, "z", "(n,), n as Quu is (n, n)", n);
        if (!(scale >= 0.0 && std::isfinite(scale)))
          throw py::value_error("scale must be finite and >= 0, got " + std::to_string(scale));
        Eigen::LLT<Mat> llt(Mat(row_map(Quu, n, n)));
        if (llt.info() != Eigen::Success) return py::none();
        Vec w = vec_map(z);
        llt.matrixU().solveInPlace(w);  // L^{-T} z: covariance (L L^T)^{-1}
        w *= std::sqrt(scale);
        if (!w.allFinite()) return py::none();  // a nearly singular Quu overflows the draw
        return to_array(w);
      },
      py::arg("Quu"), py::arg("z"), py::arg("scale"),
      "sqrt(scale) L^{-T} z for a symmetric Quu = L L^T (a draw of N(0, scale Quu^{-1}) from z ~ N(0, I)); None "
      "when Quu is not positive definite or the draw overflows.");
}

}  // namespace adaptmpc::bind
