// Binding of the network prior's dynamics model (mlp.hpp).
#include <memory>
#include <string>

#include "adaptmpc/mlp.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

Mat matrix(const Array& a, const char* name, py::ssize_t rows, py::ssize_t cols) {
  expect_shape(a, name, "(rows, cols)", {rows, cols});
  expect_finite(a, name);
  return row_map(a, rows, cols);
}

Vec vector(const Array& a, const char* name, py::ssize_t n) { return vec_map(checked_vec(a, name, "(n,)", n)); }

struct MLPHolder {
  std::unique_ptr<DynamicsMLP> mlp;
  std::atomic<bool> busy{false};
};

}  // namespace

void register_mlp(py::module_& m) {
  py::class_<MLPHolder>(m, "DynamicsMLP", py::module_local())
      .def(py::init([](int dx, int du, bool context, const std::string& activation, Array W1, Array b1, Array W2,
                       Array b2, Array W3, Array b3, Array in_mean, Array in_std, Array acc_mean, Array acc_std,
                       Array base, Array gain) {
             if (dx < 1 || du < 1) throw py::value_error("dx and du must be >= 1");
             Activation act;
             if (activation == "relu") {
               act = Activation::kReLU;
             } else if (activation == "silu") {
               act = Activation::kSiLU;
             } else if (activation == "tanh") {
               act = Activation::kTanh;
             } else {
               throw py::value_error("activation must be relu, silu or tanh, got '" + activation + "'");
             }
             expect_ndim(W1, "W1", "(H1, n_in)", 2);
             expect_ndim(W2, "W2", "(H2, H1)", 2);
             expect_ndim(W3, "W3", "(n_acc, H2)", 2);
             const py::ssize_t h1 = W1.shape(0), h2 = W2.shape(0), n_acc = W3.shape(0);
             const py::ssize_t n = dx + du, n_in = (context ? 2 : 1) * n;
             MLPWeights w{dx, du, context, act,
                          matrix(W1, "W1", h1, n_in), matrix(W2, "W2", h2, h1), matrix(W3, "W3", n_acc, h2),
                          vector(b1, "b1", h1), vector(b2, "b2", h2), vector(b3, "b3", n_acc),
                          vector(in_mean, "in_mean", n_in), vector(in_std, "in_std", n_in),
                          vector(acc_mean, "acc_mean", n_acc), vector(acc_std, "acc_std", n_acc),
                          matrix(base, "base", dx, n), matrix(gain, "gain", dx, n_acc)};
             auto h = std::make_unique<MLPHolder>();
             try {
               h->mlp = std::make_unique<DynamicsMLP>(std::move(w));
             } catch (const std::invalid_argument& err) {
               throw py::value_error(err.what());
             }
             return h;
           }),
           py::arg("dx"), py::arg("du"), py::arg("context"), py::arg("activation"), py::arg("W1"), py::arg("b1"),
           py::arg("W2"), py::arg("b2"), py::arg("W3"), py::arg("b3"), py::arg("in_mean"), py::arg("in_std"),
           py::arg("acc_mean"), py::arg("acc_std"), py::arg("base"), py::arg("gain"))
      .def_property_readonly("dx", [](const MLPHolder& h) { return h.mlp->dx(); })
      .def_property_readonly("du", [](const MLPHolder& h) { return h.mlp->du(); })
      .def(
          "linearize",
          [](MLPHolder& h, Array X_prev, Array U_prev, Array X, Array U) {
            const py::ssize_t dx = h.mlp->dx(), du = h.mlp->du();
            expect_ndim(X, "X", "(T, dX)", 2);
            const py::ssize_t T = X.shape(0);
            if (T < 1) throw py::value_error("X must hold at least one context, got shape " + shape_string(X));
            expect_shape(X, "X", "(T, dX)", {T, dx});
            expect_shape(U, "U", "(T, dU)", {T, du});
            expect_shape(X_prev, "X_prev", "(T, dX)", {T, dx});
            expect_shape(U_prev, "U_prev", "(T, dU)", {T, du});
            expect_finite(X, "X");
            expect_finite(U, "U");
            expect_finite(X_prev, "X_prev");
            expect_finite(U_prev, "U_prev");
            Array f = new_array({T, dx}), J = new_array({T, dx, dx + du});
            BusyGuard busy(h.busy, "DynamicsMLP");
            {
              py::gil_scoped_release release;
              const int Ti = static_cast<int>(T), dxi = static_cast<int>(dx), dui = static_cast<int>(du);
              h.mlp->linearize(ConstStack(X_prev.data(), Ti, dxi, 1), ConstStack(U_prev.data(), Ti, dui, 1),
                               ConstStack(X.data(), Ti, dxi, 1), ConstStack(U.data(), Ti, dui, 1),
                               Stack(f.mutable_data(), Ti, dxi, 1), Stack(J.mutable_data(), Ti, dxi, dxi + dui));
            }
            return py::make_tuple(f, J);
          },
          py::arg("X_prev"), py::arg("U_prev"), py::arg("X"), py::arg("U"),
          "The network's next states f (T, dX) and Jacobians J (T, dX, dX+dU) at T contexts.")
      .def(
          "along_plan",
          [](MLPHolder& h, Array x, Array U, Array Fxu, Array fc, Array f0, Array J0) -> py::object {
            const py::ssize_t dx = h.mlp->dx(), du = h.mlp->du(), n = dx + du;
            expect_ndim(U, "U", "(H, dU)", 2);
            const py::ssize_t H = U.shape(0);
            if (H < 1) throw py::value_error("U must hold at least one control, got shape " + shape_string(U));
            expect_shape(U, "U", "(H, dU)", {H, du});
            expect_finite(U, "U");
            checked_vec(x, "x", "(dX,)", dx);
            expect_shape(Fxu, "Fxu", "(dX, dX+dU)", {dx, n});
            expect_finite(Fxu, "Fxu");
            checked_vec(fc, "fc", "(dX,)", dx);
            checked_vec(f0, "f0", "(dX,)", dx);
            expect_shape(J0, "J0", "(dX, dX+dU)", {dx, n});
            expect_finite(J0, "J0");
            Array F = new_array({H, dx, n}), f = new_array({H, dx});
            BusyGuard busy(h.busy, "DynamicsMLP");
            bool ok = false;
            {
              py::gil_scoped_release release;
              const int Hi = static_cast<int>(H), dxi = static_cast<int>(dx), ni = static_cast<int>(n);
              ok = h.mlp->along_plan(vec_map(x), ConstStack(U.data(), Hi, 1, ni - dxi), row_map(Fxu, dx, n),
                                     vec_map(fc), vec_map(f0), row_map(J0, dx, n), Stack(F.mutable_data(), Hi, dxi, ni),
                                     Stack(f.mutable_data(), Hi, dxi, 1));
            }
            if (!ok) return py::none();
            return py::make_tuple(F, f);
          },
          py::arg("x"), py::arg("U"), py::arg("Fxu"), py::arg("fc"), py::arg("f0"), py::arg("J0"),
          "A control step's models per plan step (F (H, dX, dX+dU), f (H, dX)) from the local model and the network "
          "linearised along the nominal, its first context's (f0, J0) given; None when not finite.");
}

}  // namespace adaptmpc::bind
