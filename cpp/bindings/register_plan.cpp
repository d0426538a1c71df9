// Bindings of the plan's models (plan_models.hpp).
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "adaptmpc/chain.hpp"

#include "adaptmpc/plan_models.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

// F (dX, n) or (T, dX, n), f (dX,) or (T, dX): their stacks of T (one model repeated).
struct Models {
  ConstStack F, f;
};

Models models(const Array& F, const Array& f, py::ssize_t T, py::ssize_t dx, py::ssize_t n) {
  const bool one = F.ndim() == 2;
  if (one) {
    expect_shape(F, "F", "(dX, dX+dU) or (T, dX, dX+dU)", {dx, n});
    expect_shape(f, "f", "(dX,), as F is one model", {dx});
  } else {
    expect_shape(F, "F", "(T, dX, dX+dU)", {T, dx, n});
    expect_shape(f, "f", "(T, dX)", {T, dx});
  }
  expect_finite(F, "F");
  expect_finite(f, "f");
  const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), ni = static_cast<int>(n);
  return {ConstStack(F.data(), Ti, dxi, ni, one), ConstStack(f.data(), Ti, dxi, 1, one)};
}

struct ChainHolder {
  std::unique_ptr<ChainKinematics> chain;
  std::atomic<bool> busy{false};
};

std::string layout_string(const std::array<int, 6>& layout) {
  std::string out = "(";
  for (std::size_t i = 0; i < layout.size(); ++i) out += (i ? ", " : "") + std::to_string(layout[i]);
  return out + ")";
}

std::array<double, 3> row3(const Array& a, py::ssize_t i) { return {a.at(i, 0), a.at(i, 1), a.at(i, 2)}; }

}  // namespace

void register_plan(py::module_& m) {
  m.def(
      "rollout",
      [](Array x0, Array F, Array f, Array U) -> py::object {
        expect_ndim(x0, "x0", "(dX,)", 1);
        expect_ndim(U, "U", "(T, dU)", 2);
        const py::ssize_t dx = x0.shape(0), T = U.shape(0), du = U.shape(1);
        checked_vec(x0, "x0", "(dX,)", dx);
        expect_finite(U, "U");
        const Models mo = models(F, f, T, dx, dx + du);
        Array X = new_array({T + 1, dx});
        bool finite = false;
        {
          py::gil_scoped_release release;
          finite = rollout(vec_map(x0), mo.F, mo.f, ConstStack(U.data(), static_cast<int>(T), 1, static_cast<int>(du)),
                           Stack(X.mutable_data(), static_cast<int>(T + 1), 1, static_cast<int>(dx)));
        }
        if (!finite) return py::none();
        return X;
      },
      py::arg("x0"), py::arg("F"), py::arg("f"), py::arg("U"),
      "X (T+1, dX) rolled out from x0 under F, f with the controls U (T, dU); None when a state is not finite.");

  m.def(
      "shift_along",
      [](Array Fxu, Array fc, Array fk, Array J, Array X, Array U) -> py::object {
        expect_ndim(Fxu, "Fxu", "(dX, dX+dU)", 2);
        const py::ssize_t dx = Fxu.shape(0), n = Fxu.shape(1), du = n - dx;
        expect_ndim(X, "X", "(T, dX)", 2);
        const py::ssize_t T = X.shape(0);
        if (T < 1 || du < 1) throw py::value_error("X must hold at least one state, and Fxu be (dX, dX+dU)");
        expect_finite(Fxu, "Fxu");
        checked_vec(fc, "fc", "(dX,)", dx);
        expect_shape(fk, "fk", "(T, dX)", {T, dx});
        expect_shape(J, "J", "(T, dX, dX+dU)", {T, dx, n});
        expect_shape(X, "X", "(T, dX)", {T, dx});
        expect_shape(U, "U", "(T, dU)", {T, du});
        expect_finite(fk, "fk");
        expect_finite(J, "J");
        expect_finite(X, "X");
        expect_finite(U, "U");
        Array F = new_array({T, dx, n}), f = new_array({T, dx});
        bool finite = false;
        {
          py::gil_scoped_release release;
          const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), ni = static_cast<int>(n);
          finite = shift_along(row_map(Fxu, dx, n), vec_map(fc), ConstStack(fk.data(), Ti, dxi, 1),
                      ConstStack(J.data(), Ti, dxi, ni), ConstStack(X.data(), Ti, 1, dxi),
                      ConstStack(U.data(), Ti, 1, ni - dxi), Stack(F.mutable_data(), Ti, dxi, ni),
                      Stack(f.mutable_data(), Ti, dxi, 1));
        }
        if (!finite) return py::none();
        return py::make_tuple(F, f);
      },
      py::arg("Fxu"), py::arg("fc"), py::arg("fk"), py::arg("J"), py::arg("X"), py::arg("U"),
      "The plan's models F (T, dX, dX+dU), f (T, dX) from the local model and the prior's linearisation along "
      "the nominal: F_t = Fxu + (J_t - J_0), f_t = fc + (c_t - c_0), c_t = fk_t - J_t [X_t; U_t]; None when a "
      "model is not finite.");

  m.def(
      "kinematic_rows",
      [](std::array<int, 6> layout, Array F, Array f, Array Qn, Array P, Array J) {
        const auto [q0, dq0, nq, p0, v0, np] = layout;
        expect_ndim(F, "F", "(T, dX, dX+dU)", 3);
        const py::ssize_t T = F.shape(0), dx = F.shape(1), n = F.shape(2);
        // Four slices of the state that do not overlap (the rows are written
        // from the model's q and dq rows, which must stay as they were).
        const std::array<std::pair<py::ssize_t, py::ssize_t>, 4> slices{
            {{q0, nq}, {dq0, nq}, {p0, np}, {v0, np}}};
        for (const auto& [start, len] : slices)
          if (start < 0 || len < 1 || start + len > dx)
            throw py::value_error("layout: q, dq, the points and their velocities must lie in the state of " +
                                  std::to_string(dx) + ", got (q0, dq0, nq, p0, v0, 3P) = " + layout_string(layout));
        if (np % 3 != 0)
          throw py::value_error("layout: 3P, the points' coordinates, must be a multiple of 3 (x, y, z of each "
                                "point), got (q0, dq0, nq, p0, v0, 3P) = " + layout_string(layout));
        for (std::size_t a = 0; a < slices.size(); ++a)
          for (std::size_t b = a + 1; b < slices.size(); ++b)
            if (slices[a].first < slices[b].first + slices[b].second &&
                slices[b].first < slices[a].first + slices[a].second)
              throw py::value_error("layout: q, dq, the points and their velocities must not overlap, got (q0, dq0, "
                                    "nq, p0, v0, 3P) = " + layout_string(layout));
        expect_shape(f, "f", "(T, dX)", {T, dx});
        expect_shape(Qn, "Qn", "(T, nq)", {T, nq});
        expect_shape(P, "P", "(T, 3P)", {T, np});
        expect_shape(J, "J", "(T, 3P, nq)", {T, np, nq});
        expect_finite(F, "F");
        expect_finite(f, "f");
        expect_finite(Qn, "Qn");
        expect_finite(P, "P");
        expect_finite(J, "J");
        Array Fo = new_array({T, dx, n}), fo = new_array({T, dx});
        std::copy(F.data(), F.data() + F.size(), Fo.mutable_data());
        std::copy(f.data(), f.data() + f.size(), fo.mutable_data());
        {
          py::gil_scoped_release release;
          const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), ni = static_cast<int>(n);
          kinematic_rows(StateLayoutView{q0, dq0, nq, p0, v0, np}, ConstStack(Qn.data(), Ti, 1, nq),
                         ConstStack(P.data(), Ti, np, 1), ConstStack(J.data(), Ti, np, nq),
                         Stack(Fo.mutable_data(), Ti, dxi, ni), Stack(fo.mutable_data(), Ti, dxi, 1));
        }
        return py::make_tuple(Fo, fo);
      },
      py::arg("layout"), py::arg("F"), py::arg("f"), py::arg("Qn"), py::arg("P"), py::arg("J"),
      "The plan's models with the points' rows from the kinematics (new arrays); layout is (q0, dq0, nq, p0, v0, "
      "3P).");

  py::class_<ChainHolder>(m, "ChainKinematics", py::module_local())
      .def(py::init([](std::vector<int> parent, Array body_pos, Array body_quat, std::vector<int> joint_body,
                       std::vector<int> joint_q, std::vector<bool> joint_hinge, Array joint_pos, Array joint_axis,
                       Array joint_q0, std::vector<int> site_body, Array site_pos, int nq) {
             const auto B = static_cast<py::ssize_t>(parent.size()), nj = static_cast<py::ssize_t>(joint_body.size()),
                        S = static_cast<py::ssize_t>(site_body.size());
             if (nq < 1) throw py::value_error("nq must be >= 1, got " + std::to_string(nq));
             if (static_cast<py::ssize_t>(joint_q.size()) != nj || static_cast<py::ssize_t>(joint_hinge.size()) != nj)
               throw py::value_error("joint_body, joint_q and joint_hinge must have one entry per joint");
             expect_shape(body_pos, "body_pos", "(B, 3)", {B, 3});
             expect_shape(body_quat, "body_quat", "(B, 4)", {B, 4});
             expect_shape(joint_pos, "joint_pos", "(J, 3)", {nj, 3});
             expect_shape(joint_axis, "joint_axis", "(J, 3)", {nj, 3});
             checked_vec(joint_q0, "joint_q0", "(J,)", nj);
             expect_shape(site_pos, "site_pos", "(S, 3)", {S, 3});
             expect_finite(body_pos, "body_pos");
             expect_finite(body_quat, "body_quat");
             expect_finite(joint_pos, "joint_pos");
             expect_finite(joint_axis, "joint_axis");
             expect_finite(site_pos, "site_pos");
             std::vector<ChainBody> bodies;
             for (py::ssize_t b = 0; b < B; ++b)
               bodies.push_back({parent[static_cast<std::size_t>(b)], row3(body_pos, b),
                                 {body_quat.at(b, 0), body_quat.at(b, 1), body_quat.at(b, 2), body_quat.at(b, 3)}});
             std::vector<ChainJoint> joints;
             for (py::ssize_t j = 0; j < nj; ++j) {
               const auto k = static_cast<std::size_t>(j);
               joints.push_back({joint_body[k], joint_q[k], static_cast<bool>(joint_hinge[k]), row3(joint_pos, j),
                                 row3(joint_axis, j), joint_q0.at(j)});
             }
             std::vector<ChainSite> sites;
             for (py::ssize_t s = 0; s < S; ++s) sites.push_back({site_body[static_cast<std::size_t>(s)], row3(site_pos, s)});
             auto h = std::make_unique<ChainHolder>();
             try {
               h->chain = std::make_unique<ChainKinematics>(std::move(bodies), std::move(joints), std::move(sites), nq);
             } catch (const std::invalid_argument& e) {
               throw py::value_error(e.what());
             }
             return h;
           }),
           py::arg("parent"), py::arg("body_pos"), py::arg("body_quat"), py::arg("joint_body"), py::arg("joint_q"),
           py::arg("joint_hinge"), py::arg("joint_pos"), py::arg("joint_axis"), py::arg("joint_q0"),
           py::arg("site_body"), py::arg("site_pos"), py::arg("nq"),
           "A chain of bodies (parent index, -1 the world; offset; rotation (w, x, y, z)), their hinge or slide joints "
           "(body, which entry of q, kind, anchor, axis, reference value) and the sites (body, offset).")
      .def_property_readonly("nq", [](const ChainHolder& h) { return h.chain->nq(); })
      .def_property_readonly("points", [](const ChainHolder& h) { return h.chain->points(); })
      .def(
          "batch",
          [](ChainHolder& h, Array Q) {
            const py::ssize_t nq = h.chain->nq(), S = h.chain->points();
            expect_ndim(Q, "Q", "(T, nq)", 2);
            const py::ssize_t T = Q.shape(0);
            expect_shape(Q, "Q", "(T, nq)", {T, nq});
            expect_finite(Q, "Q");
            Array P = new_array({T, 3 * S}), J = new_array({T, 3 * S, nq});
            BusyGuard busy(h.busy, "ChainKinematics");
            {
              py::gil_scoped_release release;
              const int Ti = static_cast<int>(T), Si = static_cast<int>(S), nqi = static_cast<int>(nq);
              h.chain->batch(ConstStack(Q.data(), Ti, 1, nqi), Stack(P.mutable_data(), Ti, 3 * Si, 1),
                             Stack(J.mutable_data(), Ti, 3 * Si, nqi));
            }
            return py::make_tuple(P, J);
          },
          py::arg("Q"), "The sites' positions P (T, 3S) and Jacobians J (T, 3S, nq) at the T rows of Q.");
}

}  // namespace adaptmpc::bind
