// Binding of the end-effector cost.
#include <pybind11/stl.h>

#include <Eigen/Eigenvalues>
#include <memory>
#include <optional>

#include "adaptmpc/cost.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

std::unique_ptr<EndEffectorCost> make_cost(int dx, int du, std::vector<int> point_index,
                                           Array targets, Array R, double w, double v,
                                           double alpha, std::optional<Array> Q,
                                           std::optional<Array> x_ref, double terminal_weight) {
  if (dx < 3 || du < 1) throw py::value_error("dx must be >= 3 and du >= 1");
  if (point_index.empty()) throw py::value_error("point_index must name at least one point");
  std::vector<char> used(static_cast<std::size_t>(dx), 0);
  for (int i : point_index) {
    if (i < 0 || i + 3 > dx)
      throw py::value_error("point_index entries must lie in [0, dx-3] = [0, " +
                            std::to_string(dx - 3) + "], got " + std::to_string(i));
    for (int a = 0; a < 3; ++a) {
      if (used[static_cast<std::size_t>(i + a)])
        throw py::value_error("point_index slices x[i:i+3] must not overlap");
      used[static_cast<std::size_t>(i + a)] = 1;
    }
  }
  const auto P = static_cast<py::ssize_t>(point_index.size());
  RowMat tgt = checked_targets(targets, P);
  expect_shape(R, "R", "(dU, dU)", {du, du});
  expect_finite(R, "R");
  expect_symmetric(R, "R");
  Mat Rm = row_map(R, du, du);
  Eigen::LLT<Mat> llt(Rm);
  if (llt.info() != Eigen::Success) throw py::value_error("R must be positive definite");
  expect_nonneg(w, "w");
  expect_nonneg(v, "v");
  expect_positive(alpha, "alpha");
  expect_nonneg(terminal_weight, "terminal_weight");
  Mat Qm = Mat::Zero(dx, dx);
  if (Q) {
    expect_shape(*Q, "Q", "(dX, dX)", {dx, dx});
    expect_finite(*Q, "Q");
    expect_symmetric(*Q, "Q");
    Qm = row_map(*Q, dx, dx);
    Eigen::SelfAdjointEigenSolver<Mat> eig(Qm, Eigen::EigenvaluesOnly);
    if (eig.eigenvalues().minCoeff() < -1e-10 * std::max(1.0, eig.eigenvalues().maxCoeff()))
      throw py::value_error("Q must be positive semi-definite");
  }
  Vec xr = Vec::Zero(dx);
  if (x_ref) {
    expect_shape(*x_ref, "x_ref", "(dX,)", {dx});
    expect_finite(*x_ref, "x_ref");
    xr = vec_map(*x_ref);
  }
  return std::make_unique<EndEffectorCost>(dx, du, std::move(point_index), tgt, Rm, w, v, alpha,
                                           Qm, xr, terminal_weight);
}

}  // namespace

void register_cost(py::module_& m) {
  py::class_<EndEffectorCost>(m, "EndEffectorCost", py::module_local())
      .def(py::init(&make_cost), py::arg("dx"), py::arg("du"), py::arg("point_index"),
           py::arg("targets"), py::arg("R"), py::arg("w") = 1.0, py::arg("v") = 0.01,
           py::arg("alpha") = 1e-5, py::arg("Q") = py::none(), py::arg("x_ref") = py::none(),
           py::arg("terminal_weight") = 1.0)
      .def_property_readonly("dx", &EndEffectorCost::dx)
      .def_property_readonly("du", &EndEffectorCost::du)
      .def_property_readonly("point_index", &EndEffectorCost::point_index)
      .def_property_readonly("targets", [](const EndEffectorCost& c) { return to_array(Mat(c.targets())); })
      .def_property_readonly("R", [](const EndEffectorCost& c) { return to_array(c.R()); })
      .def_property_readonly("Q", [](const EndEffectorCost& c) { return to_array(c.Q()); })
      .def_property_readonly("x_ref", [](const EndEffectorCost& c) { return to_array(c.x_ref()); })
      .def_property_readonly("w", &EndEffectorCost::w)
      .def_property_readonly("v", &EndEffectorCost::v)
      .def_property_readonly("alpha", &EndEffectorCost::alpha)
      .def_property_readonly("terminal_weight", &EndEffectorCost::terminal_weight)
      .def("set_targets",
           [](EndEffectorCost& c, Array targets) {
             c.set_targets(checked_targets(targets, static_cast<py::ssize_t>(c.point_index().size())));
           },
           py::arg("targets"))
      .def("distance",
           [](const EndEffectorCost& c, Array x) {
             checked_vec(x, "x", "(dX,)", c.dx());
             return std::sqrt(c.distance_sq(vec_map(x)));
           },
           py::arg("x"))
      .def("stage",
           [](const EndEffectorCost& c, Array x, Array u) {
             checked_vec(x, "x", "(dX,)", c.dx());
             checked_vec(u, "u", "(dU,)", c.du());
             return c.stage(vec_map(x), vec_map(u));
           },
           py::arg("x"), py::arg("u"))
      .def("terminal",
           [](const EndEffectorCost& c, Array x) {
             checked_vec(x, "x", "(dX,)", c.dx());
             return c.terminal(vec_map(x));
           },
           py::arg("x"))
      .def("expand",
           [](const EndEffectorCost& c, Array x, Array u) {
             checked_vec(x, "x", "(dX,)", c.dx());
             checked_vec(u, "u", "(dU,)", c.du());
             const int n = c.dx() + c.du();
             Vec g(n);
             Mat H(n, n);
             c.expand(vec_map(x), vec_map(u), g, H);
             return py::make_tuple(to_array(g), to_array(H));
           },
           py::arg("x"), py::arg("u"))
      .def("terminal_expand",
           [](const EndEffectorCost& c, Array x) {
             checked_vec(x, "x", "(dX,)", c.dx());
             Vec g(c.dx());
             Mat H(c.dx(), c.dx());
             c.terminal_expand(vec_map(x), g, H);
             return py::make_tuple(to_array(g), to_array(H));
           },
           py::arg("x"));
}

}  // namespace adaptmpc::bind
