// Bindings of the online NIW estimator, the MAP posterior, Gaussian
// conditioning and the adaptive forgetting rule.
#include <algorithm>
#include <cstring>
#include <memory>
#include <utility>
#include <vector>

#include "adaptmpc/niw.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

// The estimators' calls that release the GIL mark their object busy
// (BusyGuard): another thread's call on the same object meanwhile is refused.
struct OnlineNIWHolder {
  explicit OnlineNIWHolder(int dim) : est(dim) {}
  OnlineNIW est;
  std::atomic<bool> busy{false};
};

struct EstimatorHolder {
  EstimatorHolder(int dx, int du, const ForgettingOptions& o, double beta_init, double n_init)
      : est(dx, du, o, beta_init, n_init),
        checked_phi(static_cast<std::size_t>(est.dim()) * static_cast<std::size_t>(est.dim())) {}
  AdaptiveEstimator est;
  std::atomic<bool> busy{false};
  // The last Phi that passed the checks (finite, symmetric): a prior that
  // gives the same matrix at every step (the linear prior) is checked once.
  // Touched only with the GIL held.
  std::vector<double> checked_phi;
  bool has_checked_phi = false;
  // The last residual covariance S of a linearised prior that passed the
  // checks (finite, symmetric, positive semi-definite): a prior's S is the
  // same at every step, so it is factorised once.
  std::vector<double> checked_S;
};

// S finite, symmetric and positive semi-definite (its LDLT's pivots >= -1e-12
// of the largest |entry|), unless it is the one checked last.
void expect_residual_cov(EstimatorHolder& h, const Array& S, py::ssize_t n) {
  expect_shape(S, "S", "(dX, dX)", {n, n});
  const auto size = static_cast<std::size_t>(n * n);
  if (h.checked_S.size() == size && std::equal(S.data(), S.data() + size, h.checked_S.begin())) return;
  expect_finite_symmetric(S, "S");
  const Eigen::Map<const Mat> m(S.data(), n, n);
  const double scale = m.cwiseAbs().maxCoeff();
  const Eigen::LDLT<Mat> ldlt(m);
  if (ldlt.info() != Eigen::Success || (ldlt.vectorD().array() < -1e-12 * scale).any())
    throw py::value_error("S must be positive semi-definite (the covariance of the prior's residuals)");
  h.checked_S.assign(S.data(), S.data() + size);
}

void expect_vec(const Array& a, const char* name, const char* what, py::ssize_t n) {
  expect_shape(a, name, what, {n});
  expect_finite(a, name);
}

// A tuple for the moments: finite, and small enough that its outer product
// is (|entry| <= 1e150), so the moments cannot overflow to inf.
void expect_tuple(const Array& p, const char* what, py::ssize_t n) {
  expect_shape(p, "p", what, {n});
  if (!(expect_finite_max_abs(p, "p") <= kMaxTupleMagnitude))
    throw py::value_error("p has entries beyond 1e150 in magnitude: its outer product would overflow the moments");
}

void expect_cov(const Array& a, const char* name, const char* what, py::ssize_t n) {
  expect_shape(a, name, what, {n, n});
  expect_finite_symmetric(a, name);
}

void expect_bounds(const std::pair<double, double>& b, const char* name, double lo, double hi) {
  if (!(std::isfinite(b.first) && std::isfinite(b.second) && b.first >= lo && b.second <= hi &&
        b.first <= b.second))
    throw py::value_error(std::string(name) + " must be (low, high) with " + std::to_string(lo) +
                          " <= low <= high <= " + std::to_string(hi));
}

ForgettingOptions checked_options(double eta0, double nu0, std::pair<double, double> beta_bounds,
                                  std::pair<double, double> n_bounds, double ridge,
                                  bool predict_first = false) {
  expect_positive(eta0, "eta0");
  expect_positive(nu0, "nu0");
  expect_bounds(beta_bounds, "beta_bounds", 0.0, 1.0);
  expect_bounds(n_bounds, "n_bounds", 0.0, std::numeric_limits<double>::max());
  expect_nonneg(ridge, "ridge");
  return ForgettingOptions{eta0, nu0, beta_bounds.first, beta_bounds.second,
                           n_bounds.first, n_bounds.second, ridge, predict_first};
}

// reset(mean, second_moment) of an object holding moments (OnlineNIW or
// AdaptiveEstimator) in h.est.
template <typename Holder>
void reset_moments(Holder& h, Array mean, Array second_moment) {
  const py::ssize_t d = h.est.dim();
  expect_vec(mean, "mean", "(dim,)", d);
  expect_cov(second_moment, "second_moment", "(dim, dim)", d);
  BusyGuard busy(h.busy, "estimator");
  h.est.reset(vec_map(mean), row_map(second_moment, d, d));
}

// The prior's arguments of one estimator step, checked before any work; a
// Phi bitwise equal to the last one that passed is not checked again.
void expect_prior(EstimatorHolder& h, const Array& Phi, const Array& mu0, double m, double n0,
                  py::ssize_t d) {
  expect_shape(Phi, "Phi", "(dim, dim)", {d, d});
  const std::size_t bytes = sizeof(double) * static_cast<std::size_t>(d * d);
  if (!(h.has_checked_phi && std::memcmp(Phi.data(), h.checked_phi.data(), bytes) == 0)) {
    h.has_checked_phi = false;
    expect_finite_symmetric(Phi, "Phi");
    std::memcpy(h.checked_phi.data(), Phi.data(), bytes);
    h.has_checked_phi = true;
  }
  expect_vec(mu0, "mu0", "(dim,)", d);
  expect_positive(m, "m");
  expect_positive(n0, "n0");
}

py::tuple forgetting_tuple(const AdaptiveEstimator& est) {
  const ForgettingResult& r = est.forgetting();
  return py::make_tuple(r.beta, r.N, r.rho, r.err_emp, r.err_prior, est.forgetting_fell_back());
}

py::tuple estimator_result(EstimatorStatus status, const AdaptiveEstimator& est, Array Fxu,
                           Array fc, Array F) {
  if (status == EstimatorStatus::kDegenerate)
    throw DegenerateCovariance(
        "the NIW posterior's covariance over [x; u] + ridge*I is not positive definite (or the "
        "posterior is not positive semi-definite); the moments, beta and N are updated");
  return py::make_tuple(Fxu, fc, F, forgetting_tuple(est));
}

}  // namespace

void register_niw(py::module_& m) {
  m.attr("RHO_GUARD") = kRhoGuard;
  m.attr("MAX_TUPLE_MAGNITUDE") = kMaxTupleMagnitude;
  py::class_<OnlineNIWHolder>(m, "OnlineNIW", py::module_local())
      .def(py::init([](int dim) {
             if (dim < 2) throw py::value_error("dim must be >= 2, got " + std::to_string(dim));
             return std::make_unique<OnlineNIWHolder>(dim);
           }),
           py::arg("dim"))
      .def_property_readonly("dim", [](const OnlineNIWHolder& h) { return h.est.dim(); })
      .def("update",
           [](OnlineNIWHolder& h, Array p, double beta) {
             expect_tuple(p, "(dim,)", h.est.dim());
             if (!(beta >= 0.0 && beta <= 1.0))
               throw py::value_error("beta must be in [0, 1], got " + std::to_string(beta));
             BusyGuard busy(h.busy, "OnlineNIW");
             py::gil_scoped_release release;
             h.est.update(vec_map(p), beta);
           },
           py::arg("p"), py::arg("beta"))
      .def("reset", &reset_moments<OnlineNIWHolder>, py::arg("mean"), py::arg("second_moment"))
      .def_property_readonly("mean",
                             [](OnlineNIWHolder& h) {
                               BusyGuard busy(h.busy, "OnlineNIW");
                               return to_array(h.est.mean());
                             })
      .def_property_readonly("second_moment",
                             [](OnlineNIWHolder& h) {
                               BusyGuard busy(h.busy, "OnlineNIW");
                               return to_array(h.est.second_moment());
                             })
      .def_property_readonly("cov", [](OnlineNIWHolder& h) {
        const py::ssize_t d = h.est.dim();
        Array a = new_array({d, d});
        BusyGuard busy(h.busy, "OnlineNIW");
        // S_hat is exactly symmetric, so its column-major storage is its row-major one.
        h.est.cov(Eigen::Map<Mat>(a.mutable_data(), d, d));
        return a;
      });

  py::class_<EstimatorHolder> estimator_class(m, "AdaptiveEstimator", py::module_local());
  estimator_class
      .def(py::init([](int dx, int du, double eta0, double nu0, std::pair<double, double> beta_bounds,
                       std::pair<double, double> n_bounds, double ridge, double beta_init,
                       double n_init, bool predict_first) {
             if (dx < 1 || du < 1) throw py::value_error("dx and du must be >= 1");
             const ForgettingOptions o =
                 checked_options(eta0, nu0, beta_bounds, n_bounds, ridge, predict_first);
             if (!(beta_init >= 0.0 && beta_init <= 1.0))
               throw py::value_error("beta_init must be in [0, 1], got " + std::to_string(beta_init));
             expect_nonneg(n_init, "n_init");
             return std::make_unique<EstimatorHolder>(dx, du, o, beta_init, n_init);
           }),
           py::arg("dx"), py::arg("du"), py::arg("eta0"), py::arg("nu0"), py::arg("beta_bounds"),
           py::arg("n_bounds"), py::arg("ridge"), py::arg("beta_init"), py::arg("n_init"),
           py::arg("predict_first") = false)
      .def_property_readonly("dx", [](const EstimatorHolder& h) { return h.est.dx(); })
      .def_property_readonly("du", [](const EstimatorHolder& h) { return h.est.du(); })
      .def_property_readonly("dim", [](const EstimatorHolder& h) { return h.est.dim(); })
      .def_property_readonly("beta", [](EstimatorHolder& h) {
        BusyGuard busy(h.busy, "estimator");
        return h.est.beta();
      })
      .def_property_readonly("N", [](EstimatorHolder& h) {
        BusyGuard busy(h.busy, "estimator");
        return h.est.N();
      })
      .def_property_readonly("mean", [](EstimatorHolder& h) {
        BusyGuard busy(h.busy, "estimator");
        return to_array(h.est.moments().mean());
      })
      .def_property_readonly("second_moment", [](EstimatorHolder& h) {
        BusyGuard busy(h.busy, "estimator");
        return to_array(h.est.moments().second_moment());
      })
      .def_property_readonly("forgetting", [](EstimatorHolder& h) {
        BusyGuard busy(h.busy, "estimator");
        return forgetting_tuple(h.est);
      })
      .def_property_readonly("cov", [](EstimatorHolder& h) {
        const py::ssize_t d = h.est.dim();
        Array a = new_array({d, d});
        BusyGuard busy(h.busy, "estimator");
        h.est.moments().cov(Eigen::Map<Mat>(a.mutable_data(), d, d));
        return a;
      })
      .def("reset", &reset_moments<EstimatorHolder>, py::arg("mean"), py::arg("second_moment"))
      .def(
          "step",
          [](EstimatorHolder& h, Array p, Array Phi, Array mu0, double m_, double n0) {
            const py::ssize_t d = h.est.dim(), n_in = h.est.n_in(), n_out = d - n_in;
            expect_tuple(p, "(dim,) = [x_prev; u_prev; x]", d);
            expect_prior(h, Phi, mu0, m_, n0, d);
            Array Fxu = new_array({n_out, n_in}), fc = new_array({n_out}), F = new_array({n_out, n_out});
            EstimatorStatus status;
            {
              py::gil_scoped_release release;
              BusyGuard busy(h.busy, "estimator");
              // Phi is symmetric: its row-major storage read column-major is Phi^T = Phi.
              status = h.est.step(vec_map(p), Eigen::Map<const Mat>(Phi.data(), d, d), vec_map(mu0),
                                  m_, n0, Eigen::Map<Mat>(Fxu.mutable_data(), n_in, n_out),
                                  VecMap(fc.mutable_data(), n_out),
                                  Eigen::Map<Mat>(F.mutable_data(), n_out, n_out));
            }
            return estimator_result(status, h.est, Fxu, fc, F);
          },
          py::arg("p"), py::arg("Phi"), py::arg("mu0"), py::arg("m"), py::arg("n0"),
          "One estimator step; returns (Fxu, fc, F, (beta, N, rho, err_emp, err_prior, fell_back)).")
      .def(
          "posterior",
          [](EstimatorHolder& h, Array Phi, Array mu0, double m_, double n0) {
            const py::ssize_t d = h.est.dim(), n_in = h.est.n_in(), n_out = d - n_in;
            expect_prior(h, Phi, mu0, m_, n0, d);
            Array Fxu = new_array({n_out, n_in}), fc = new_array({n_out}), F = new_array({n_out, n_out});
            EstimatorStatus status;
            {
              py::gil_scoped_release release;
              BusyGuard busy(h.busy, "estimator");
              status = h.est.posterior(Eigen::Map<const Mat>(Phi.data(), d, d), vec_map(mu0), m_, n0,
                                       Eigen::Map<Mat>(Fxu.mutable_data(), n_in, n_out),
                                       VecMap(fc.mutable_data(), n_out),
                                       Eigen::Map<Mat>(F.mutable_data(), n_out, n_out));
            }
            return estimator_result(status, h.est, Fxu, fc, F);
          },
          py::arg("Phi"), py::arg("mu0"), py::arg("m"), py::arg("n0"),
          "The posterior dynamics without a new transition; returns the same tuple as step().");

  // The linearised prior's steps (set_linearized_prior, then step or
  // posterior); None when the prior's parameters overflow.
  auto linearized = [](EstimatorHolder& h, const Array* p, const Array& x, const Array& u, const Array& f,
                       const Array& J, double alpha, const Array& S, double m_, double n0) -> py::object {
    const py::ssize_t dx = h.est.dx(), du = h.est.du(), d = h.est.dim(), n_in = h.est.n_in(), n_out = d - n_in;
    if (p != nullptr) expect_tuple(*p, "(dim,) = [x_prev; u_prev; x]", d);
    checked_vec(x, "x", "(dX,)", dx);
    checked_vec(u, "u", "(dU,)", du);
    checked_vec(f, "f", "(dX,)", dx);
    expect_shape(J, "J", "(dX, dX+dU)", {dx, dx + du});
    expect_finite(J, "J");
    expect_residual_cov(h, S, dx);
    expect_positive(alpha, "alpha");
    expect_positive(m_, "m");
    expect_positive(n0, "n0");
    Array Fxu = new_array({n_out, n_in}), fc = new_array({n_out}), F = new_array({n_out, n_out});
    BusyGuard busy(h.busy, "estimator");
    EstimatorStatus status;
    bool finite = false;
    {
      py::gil_scoped_release release;
      finite = h.est.set_linearized_prior(vec_map(x), vec_map(u), vec_map(f), row_map(J, dx, dx + du), alpha,
                                          Eigen::Map<const Mat>(S.data(), dx, dx), n0);
    }
    if (!finite) return py::none();  // with the GIL held
    {
      py::gil_scoped_release release;
      const Mat& Phi = h.est.linearized_Phi();
      const Vec& mu0 = h.est.linearized_mu0();
      Eigen::Map<Mat> FxuT(Fxu.mutable_data(), n_in, n_out), Fm(F.mutable_data(), n_out, n_out);
      VecMap fcm(fc.mutable_data(), n_out);
      status = p != nullptr ? h.est.step(vec_map(*p), Phi, mu0, m_, n0, FxuT, fcm, Fm)
                            : h.est.posterior(Phi, mu0, m_, n0, FxuT, fcm, Fm);
    }
    return estimator_result(status, h.est, Fxu, fc, F);
  };
  estimator_class
      .def(
          "step_linearized",
          [linearized](EstimatorHolder& h, Array p, Array x, Array u, Array f, Array J, double alpha, Array S,
                       double m_, double n0) { return linearized(h, &p, x, u, f, J, alpha, S, m_, n0); },
          py::arg("p"), py::arg("x"), py::arg("u"), py::arg("f"), py::arg("J"), py::arg("alpha"), py::arg("S"),
          py::arg("m"), py::arg("n0"),
          "step() under the NIW parameters of a model linearised at (x, u): mu0 = [x; u; f], Phi = n0 [[alpha I, "
          "alpha J^T], [alpha J, alpha J J^T + S]], built in the core; None when they overflow.")
      .def(
          "posterior_linearized",
          [linearized](EstimatorHolder& h, Array x, Array u, Array f, Array J, double alpha, Array S, double m_,
                       double n0) { return linearized(h, nullptr, x, u, f, J, alpha, S, m_, n0); },
          py::arg("x"), py::arg("u"), py::arg("f"), py::arg("J"), py::arg("alpha"), py::arg("S"), py::arg("m"),
          py::arg("n0"), "posterior() under the NIW parameters of a linearised model; None when they overflow.");

  m.def(
      "niw_map",
      [](Array mu_hat, Array S_hat, double N, Array Phi, Array mu0, double m_, double n0) {
        expect_ndim(mu_hat, "mu_hat", "(d,)", 1);
        const py::ssize_t d = mu_hat.shape(0);
        if (d < 1) throw py::value_error("mu_hat must have at least one entry, got shape (0,)");
        expect_vec(mu_hat, "mu_hat", "(d,)", d);
        expect_cov(S_hat, "S_hat", "(d, d)", d);
        expect_cov(Phi, "Phi", "(d, d)", d);
        expect_vec(mu0, "mu0", "(d,)", d);
        expect_nonneg(N, "N");
        expect_positive(m_, "m");
        expect_positive(n0, "n0");
        Array mu = new_array({d}), Sigma = new_array({d, d});
        double* mup = mu.mutable_data();
        double* Sp = Sigma.mutable_data();
        {
          py::gil_scoped_release release;
          // Row-major symmetric inputs read as column-major are their own transposes.
          Eigen::Map<const Mat> Sh(S_hat.data(), d, d), Ph(Phi.data(), d, d);
          Eigen::Map<Mat> Sg(Sp, d, d);
          niw_map(vec_map(mu_hat), Sh, N, Ph, vec_map(mu0), m_, n0, VecMap(mup, d), Sg);
        }
        return py::make_tuple(mu, Sigma);
      },
      py::arg("mu_hat"), py::arg("S_hat"), py::arg("N"), py::arg("Phi"), py::arg("mu0"),
      py::arg("m"), py::arg("n0"), "NIW MAP posterior; returns (mu, Sigma).");

  m.def(
      "condition_gaussian",
      [](Array mu, Array Sigma, int n_in, double ridge) {
        expect_ndim(mu, "mu", "(d,)", 1);
        const py::ssize_t d = mu.shape(0);
        if (n_in < 1 || n_in >= d)
          throw py::value_error("n_in must satisfy 1 <= n_in < d = " + std::to_string(d) +
                                ", got " + std::to_string(n_in));
        expect_vec(mu, "mu", "(d,)", d);
        expect_cov(Sigma, "Sigma", "(d, d)", d);
        expect_nonneg(ridge, "ridge");
        const py::ssize_t n_out = d - n_in;
        Array Fxu = new_array({n_out, n_in}), fc = new_array({n_out}), F = new_array({n_out, n_out});
        double* Fxup = Fxu.mutable_data();
        double* fcp = fc.mutable_data();
        double* Fp = F.mutable_data();
        {
          py::gil_scoped_release release;
          GaussianConditioner cond(static_cast<int>(d), n_in);
          Eigen::Map<const Mat> S(Sigma.data(), d, d);  // symmetric: layout does not matter
          Eigen::Map<Mat> FxuT_map(Fxup, n_in, n_out);  // row-major Fxu == col-major Fxu^T
          Eigen::Map<Mat> F_map(Fp, n_out, n_out);
          cond.condition(vec_map(mu), S, ridge, FxuT_map, VecMap(fcp, n_out), F_map);
        }
        return py::make_tuple(Fxu, fc, F);
      },
      py::arg("mu"), py::arg("Sigma"), py::arg("n_in"), py::arg("ridge") = 1e-6,
      "Conditions N(mu, Sigma) on its first n_in entries; returns (Fxu, fc, F).");

  m.def(
      "adapt_forgetting",
      [](Array mu_hat, Array S_hat, Array mu0, Array Phi, double n0, Array xu_prev, Array x,
         double eta0, double nu0, std::pair<double, double> beta_bounds,
         std::pair<double, double> n_bounds, double ridge) {
        expect_ndim(mu_hat, "mu_hat", "(d,)", 1);
        const py::ssize_t d = mu_hat.shape(0);
        expect_ndim(xu_prev, "xu_prev", "(dX+dU,)", 1);
        const py::ssize_t n_in = xu_prev.shape(0);
        if (n_in < 1 || n_in >= d)
          throw py::value_error("xu_prev must be shorter than mu_hat (d = " + std::to_string(d) +
                                "), got length " + std::to_string(n_in));
        expect_vec(mu_hat, "mu_hat", "(d,)", d);
        expect_cov(S_hat, "S_hat", "(d, d)", d);
        expect_vec(mu0, "mu0", "(d,)", d);
        expect_cov(Phi, "Phi", "(d, d)", d);
        expect_vec(xu_prev, "xu_prev", "(dX+dU,)", n_in);
        expect_vec(x, "x", "(dX,) with dX = d - len(xu_prev)", d - n_in);
        expect_positive(n0, "n0");
        const ForgettingOptions o = checked_options(eta0, nu0, beta_bounds, n_bounds, ridge);
        ForgettingResult r{};
        {
          py::gil_scoped_release release;
          ForgettingRule rule(static_cast<int>(d), static_cast<int>(n_in), o);
          Eigen::Map<const Mat> S(S_hat.data(), d, d), P(Phi.data(), d, d);
          r = rule.update(vec_map(mu_hat), S, vec_map(mu0), P, n0, vec_map(xu_prev), vec_map(x));
        }
        return py::make_tuple(r.beta, r.N, r.rho, r.err_emp, r.err_prior);
      },
      py::arg("mu_hat"), py::arg("S_hat"), py::arg("mu0"), py::arg("Phi"), py::arg("n0"),
      py::arg("xu_prev"), py::arg("x"), py::arg("eta0"), py::arg("nu0"), py::arg("beta_bounds"),
      py::arg("n_bounds"), py::arg("ridge"),
      "Adaptive forgetting (paper Eq. 5); returns (beta, N, rho, err_emp, err_prior).");
}

}  // namespace adaptmpc::bind
