// Bindings of the online NIW estimator, the MAP posterior, Gaussian
// conditioning and the adaptive forgetting rule.
#include <memory>
#include <mutex>
#include <utility>

#include "adaptmpc/niw.hpp"
#include "checks.hpp"

namespace adaptmpc::bind {

namespace {

struct OnlineNIWHolder {
  explicit OnlineNIWHolder(int dim)
      : est(dim), S_hat(dim, dim), mu(dim), Sigma(dim, dim) {}
  OnlineNIW est;
  // Workspace of dynamics(): the posterior and its conditioner, sized once.
  Mat S_hat;
  Vec mu;
  Mat Sigma;
  std::unique_ptr<GaussianConditioner> cond;
  std::mutex mutex;
};

void expect_vec(const Array& a, const char* name, const char* what, py::ssize_t n) {
  expect_shape(a, name, what, {n});
  expect_finite(a, name);
}

void expect_cov(const Array& a, const char* name, const char* what, py::ssize_t n) {
  expect_shape(a, name, what, {n, n});
  expect_finite(a, name);
  expect_symmetric(a, name);
}

void expect_bounds(const std::pair<double, double>& b, const char* name, double lo, double hi) {
  if (!(std::isfinite(b.first) && std::isfinite(b.second) && b.first >= lo && b.second <= hi &&
        b.first <= b.second))
    throw py::value_error(std::string(name) + " must be (low, high) with " + std::to_string(lo) +
                          " <= low <= high <= " + std::to_string(hi));
}

}  // namespace

void register_niw(py::module_& m) {
  py::class_<OnlineNIWHolder>(m, "OnlineNIW")
      .def(py::init([](int dim) {
             if (dim < 2) throw py::value_error("dim must be >= 2, got " + std::to_string(dim));
             return std::make_unique<OnlineNIWHolder>(dim);
           }),
           py::arg("dim"))
      .def_property_readonly("dim", [](const OnlineNIWHolder& h) { return h.est.dim(); })
      .def("update",
           [](OnlineNIWHolder& h, Array p, double beta) {
             expect_vec(p, "p", "(dim,)", h.est.dim());
             if (!(beta >= 0.0 && beta <= 1.0))
               throw py::value_error("beta must be in [0, 1], got " + std::to_string(beta));
             py::gil_scoped_release release;
             std::lock_guard<std::mutex> lock(h.mutex);
             h.est.update(vec_map(p), beta);
           },
           py::arg("p"), py::arg("beta"))
      .def("reset",
           [](OnlineNIWHolder& h, Array mean, Array second_moment) {
             const py::ssize_t d = h.est.dim();
             expect_vec(mean, "mean", "(dim,)", d);
             expect_cov(second_moment, "second_moment", "(dim, dim)", d);
             std::lock_guard<std::mutex> lock(h.mutex);
             h.est.reset(vec_map(mean), row_map(second_moment, d, d));
           },
           py::arg("mean"), py::arg("second_moment"))
      .def_property_readonly("mean",
                             [](OnlineNIWHolder& h) {
                               std::lock_guard<std::mutex> lock(h.mutex);
                               const Vec& mu = h.est.mean();
                               Array a = new_array({mu.size()});
                               VecMap(a.mutable_data(), mu.size()) = mu;
                               return a;
                             })
      .def_property_readonly("second_moment",
                             [](OnlineNIWHolder& h) {
                               std::lock_guard<std::mutex> lock(h.mutex);
                               return to_array(h.est.second_moment());
                             })
      .def(
          "dynamics",
          [](OnlineNIWHolder& h, Array Phi, Array mu0, double m_, double n0, double N, int n_in,
             double ridge) {
            const py::ssize_t d = h.est.dim();
            expect_cov(Phi, "Phi", "(dim, dim)", d);
            expect_vec(mu0, "mu0", "(dim,)", d);
            expect_positive(m_, "m");
            expect_positive(n0, "n0");
            expect_nonneg(N, "N");
            if (n_in < 1 || n_in >= d)
              throw py::value_error("n_in must satisfy 1 <= n_in < dim = " + std::to_string(d));
            expect_nonneg(ridge, "ridge");
            const py::ssize_t n_out = d - n_in;
            Array Fxu = new_array({n_out, n_in}), fc = new_array({n_out}),
                  F = new_array({n_out, n_out});
            double* Fxup = Fxu.mutable_data();
            double* fcp = fc.mutable_data();
            double* Fp = F.mutable_data();
            {
              py::gil_scoped_release release;
              std::lock_guard<std::mutex> lock(h.mutex);
              if (!h.cond || h.cond->n_in() != n_in)
                h.cond = std::make_unique<GaussianConditioner>(static_cast<int>(d), n_in);
              h.est.cov(h.S_hat);
              const Eigen::Map<const Mat> P(Phi.data(), d, d);
              niw_map(h.est.mean(), h.S_hat, N, P, vec_map(mu0), m_, n0, h.mu, h.Sigma);
              Eigen::Map<Mat> FxuT_map(Fxup, n_in, n_out);  // row-major Fxu == col-major Fxu^T
              Eigen::Map<Mat> F_map(Fp, n_out, n_out);
              h.cond->condition(h.mu, h.Sigma, ridge, FxuT_map, VecMap(fcp, n_out), F_map);
            }
            return py::make_tuple(Fxu, fc, F);
          },
          py::arg("Phi"), py::arg("mu0"), py::arg("m"), py::arg("n0"), py::arg("N"),
          py::arg("n_in"), py::arg("ridge") = 1e-6,
          "Posterior dynamics: niw_map of the current moments, conditioned on [x; u].")
      .def_property_readonly("cov", [](OnlineNIWHolder& h) {
        const py::ssize_t d = h.est.dim();
        Array a = new_array({d, d});
        std::lock_guard<std::mutex> lock(h.mutex);
        Mat S(d, d);
        h.est.cov(S);
        RowMap(a.mutable_data(), d, d) = S;
        return a;
      });

  m.def(
      "niw_map",
      [](Array mu_hat, Array S_hat, double N, Array Phi, Array mu0, double m_, double n0) {
        expect_ndim(mu_hat, "mu_hat", "(d,)", 1);
        const py::ssize_t d = mu_hat.shape(0);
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
        expect_positive(eta0, "eta0");
        expect_positive(nu0, "nu0");
        expect_bounds(beta_bounds, "beta_bounds", 0.0, 1.0);
        expect_bounds(n_bounds, "n_bounds", 0.0, std::numeric_limits<double>::max());
        expect_nonneg(ridge, "ridge");
        ForgettingOptions o;
        o.eta0 = eta0;
        o.nu0 = nu0;
        o.beta_min = beta_bounds.first;
        o.beta_max = beta_bounds.second;
        o.n_min = n_bounds.first;
        o.n_max = n_bounds.second;
        o.ridge = ridge;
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
      py::arg("xu_prev"), py::arg("x"), py::arg("eta0") = 8.0, py::arg("nu0") = 1.0,
      py::arg("beta_bounds") = std::make_pair(0.1, 0.99),
      py::arg("n_bounds") = std::make_pair(0.1, 1e4), py::arg("ridge") = 1e-6,
      "Adaptive forgetting (paper Eq. 5); returns (beta, N, rho, err_emp, err_prior).");
}

}  // namespace adaptmpc::bind
