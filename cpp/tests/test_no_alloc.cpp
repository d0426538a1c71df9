// Checks that the per-step calls of the core allocate nothing: Eigen's
// runtime malloc guard catches its own heap use and a counting operator new
// catches everything else. Built by `make test` (CMake option
// ADAPTMPC_BUILD_CPP_TESTS) with assertions enabled.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>

#include "adaptmpc/chain.hpp"
#include "adaptmpc/ilqr.hpp"
#include "adaptmpc/lqr.hpp"
#include "adaptmpc/mlp.hpp"
#include "adaptmpc/niw.hpp"
#include "adaptmpc/plan_models.hpp"

static std::atomic<long> g_news{0};

void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace adaptmpc;

namespace {

int failures = 0;

template <typename Fn>
void expect_no_alloc(const char* what, Fn&& fn) {
  fn();  // warm-up: first calls may size lazily
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  fn();
  Eigen::internal::set_is_malloc_allowed(true);
  const long news = g_news.load() - before;
  std::printf("%-40s %s\n", what, news == 0 ? "no allocation" : "ALLOCATES");
  std::fflush(stdout);
  if (news != 0) ++failures;
}

}  // namespace

int main() {
  const int T = 15, dx = 32, du = 7, n = dx + du;
  std::mt19937 gen(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto fill = [&](double* p, std::size_t count, double scale) {
    for (std::size_t i = 0; i < count; ++i) p[i] = scale * normal(gen);
  };

  // LQR backward pass on a random convex problem.
  std::vector<double> F(T * dx * n), f(T * dx), C(T * n * n), c(T * n);
  fill(F.data(), F.size(), 0.1);
  fill(f.data(), f.size(), 1.0);
  fill(c.data(), c.size(), 1.0);
  for (int t = 0; t < T; ++t) {
    Mat A = Mat::Random(n, n);
    RowMap(C.data() + t * n * n, n, n) = A * A.transpose() / n + 0.1 * Mat::Identity(n, n);
  }
  std::vector<double> K(T * du * dx), k(T * du), Quu(T * du * du), Vxx(T * dx * dx), Vx(T * dx);
  LQRBackward lqr(T, dx, du);
  const LQRProblem prob{ConstStack(F.data(), T, dx, n), ConstStack(f.data(), T, dx, 1),
                        ConstStack(C.data(), T, n, n), ConstStack(c.data(), T, n, 1)};
  const LQRSolutionView out{Stack(K.data(), T, du, dx), Stack(k.data(), T, du, 1), Stack(Quu.data(), T, du, du),
                            Stack(Vxx.data(), T, dx, dx), Stack(Vx.data(), T, dx, 1)};
  expect_no_alloc("LQRBackward::run", [&] { lqr.run(prob, out, 0.95, 0.0); });

  // iLQR with and without torque limits.
  std::vector<int> points{14, 17, 20};
  RowMat targets = RowMat::Random(3, 3) * 0.1;
  EndEffectorCost cost(dx, du, points, targets, 1e-2 * Mat::Identity(du, du), 1.0, 0.01, 1e-5,
                       0.01 * Mat::Identity(dx, dx), Vec::Zero(dx), 1.0);
  std::vector<double> Fd(T * dx * n, 0.0), fd(T * dx, 0.0), u0(T * du, 0.0);
  for (int t = 0; t < T; ++t) {
    RowMap Ft(Fd.data() + t * dx * n, dx, n);
    Ft.leftCols(dx) = Mat::Identity(dx, dx) + 0.01 * Mat::Random(dx, dx);
    Ft.rightCols(du) = 0.1 * Mat::Random(dx, du);
  }
  const ILQRDynamics dyn{ConstStack(Fd.data(), T, dx, n), ConstStack(fd.data(), T, dx, 1)};
  const ConstStack U0(u0.data(), T, 1, du);
  const Vec x0 = 0.1 * Vec::Random(dx);
  ILQROptions opts;
  opts.gamma = 0.95;
  opts.max_iter = 5;
  ILQR free_solver(T, dx, du, std::nullopt, std::nullopt, opts);
  expect_no_alloc("ILQR::solve (no limits)", [&] { free_solver.solve(x0, dyn, cost, U0); });
  ILQR boxed(T, dx, du, Vec(-0.2 * Vec::Ones(du)), Vec(0.2 * Vec::Ones(du)), opts);
  expect_no_alloc("ILQR::solve (torque limits)", [&] { boxed.solve(x0, dyn, cost, U0); });
  // One model for the whole horizon (repeated), as the adaptive controller plans.
  const ILQRDynamics invariant{ConstStack(Fd.data(), T, dx, n, true), ConstStack(fd.data(), T, dx, 1, true)};
  expect_no_alloc("ILQR::solve (one model, repeated)", [&] { boxed.solve(x0, invariant, cost, U0); });
  // Against targets held elsewhere, as the binding plans.
  const RowMat other = RowMat::Random(3, 3) * 0.1;
  const RetargetedCost retargeted(cost, other.data());
  expect_no_alloc("ILQR::solve (retargeted cost)", [&] { boxed.solve(x0, dyn, retargeted, U0); });

  // Estimator, posterior, conditioning, forgetting.
  const int d = 2 * dx + du;
  OnlineNIW est(d);
  Mat S = Mat::Random(d, d);
  S = S * S.transpose() / d + Mat::Identity(d, d);
  est.reset(Vec::Zero(d), S);
  const Vec p = Vec::Random(d);
  Mat S_hat(d, d), Sigma(d, d), Fxu_T(n, dx), Fc(dx, dx);
  Vec mu(d), fc(dx);
  GaussianConditioner cond(d, n);
  ForgettingRule rule(d, n, ForgettingOptions{8.0, 1.0, 0.1, 0.99, 0.1, 1e4, 1e-6});
  expect_no_alloc("OnlineNIW::update + cov", [&] {
    est.update(p, 0.9);
    est.cov(S_hat);
  });
  const Vec mu0 = Vec::Zero(d);
  expect_no_alloc("niw_map", [&] { niw_map(est.mean(), S_hat, 5.0, S, mu0, 1.0, 1.0, mu, Sigma); });
  expect_no_alloc("GaussianConditioner::condition",
                  [&] { cond.condition(mu, Sigma, 1e-6, Fxu_T, fc, Fc); });
  expect_no_alloc("ForgettingRule::update", [&] {
    rule.update(est.mean(), S_hat, mu, Sigma, 1.0, p.head(n), p.tail(dx));
  });

  // The whole estimator step, with a prior that changes at every call (no
  // factor reused) and one that does not.
  AdaptiveEstimator estimator(dx, du, ForgettingOptions{8.0, 1.0, 0.1, 0.99, 0.1, 1e4, 1e-6}, 0.9, 1.0);
  estimator.reset(Vec::Zero(d), S);
  Mat Phi = S;
  expect_no_alloc("AdaptiveEstimator::step (prior changes)", [&] {
    Phi(0, 0) += 1e-3;
    estimator.step(p, Phi, mu0, 1.0, 1.0, Fxu_T, fc, Fc);
  });
  expect_no_alloc("AdaptiveEstimator::step (same prior)",
                  [&] { estimator.step(p, S, mu0, 1.0, 1.0, Fxu_T, fc, Fc); });
  expect_no_alloc("AdaptiveEstimator::posterior",
                  [&] { estimator.posterior(S, mu0, 1.0, 1.0, Fxu_T, fc, Fc); });
  AdaptiveEstimator first(dx, du, ForgettingOptions{8.0, 1.0, 0.1, 0.99, 0.1, 1e4, 1e-6, true}, 0.9, 1.0);
  first.reset(Vec::Zero(d), S);
  expect_no_alloc("AdaptiveEstimator::step (predict first)", [&] {
    Phi(0, 0) += 1e-3;
    first.step(p, Phi, mu0, 1.0, 1.0, Fxu_T, fc, Fc);
  });

  // The estimator under a linearised prior, its parameters built in the core.
  {
    const Vec xs = Vec::Random(dx), us = Vec::Random(du), fs = Vec::Random(dx);
    const RowMat Jl = 0.1 * RowMat::Random(dx, n);
    const Mat Sres = 0.01 * Mat::Identity(dx, dx);
    expect_no_alloc("AdaptiveEstimator::set_linearized_prior + step", [&] {
      estimator.set_linearized_prior(xs, us, fs, CRowMap(Jl.data(), dx, n), 0.5, Sres, 1.0);
      estimator.step(p, estimator.linearized_Phi(), estimator.linearized_mu0(), 1.0, 1.0, Fxu_T, fc, Fc);
    });
  }

  // The plan's models: the network along the plan, the rollout, the shift,
  // the chain kinematics and the points' rows.
  {
    const int h1 = 60, h2 = 40, n_acc = 16;
    MLPWeights w{dx, du, true, Activation::kSiLU, Mat::Random(h1, 2 * n) * 0.1, Mat::Random(h2, h1) * 0.1,
                 Mat::Random(n_acc, h2) * 0.1, Vec::Random(h1), Vec::Random(h2), Vec::Random(n_acc),
                 Vec::Zero(2 * n), Vec::Ones(2 * n), Vec::Zero(n_acc), Vec::Ones(n_acc),
                 Mat::Identity(dx, n), Mat::Zero(dx, n_acc)};
    for (int k = 0; k < n_acc; ++k) w.gain(k, k) = 0.01;
    DynamicsMLP mlp(std::move(w));
    std::vector<double> Fp(T * dx * n), fp(T * dx), Xs(T * dx), Us(T * du), fk(T * dx), Jk(T * dx * n);
    fill(Xs.data(), Xs.size(), 0.1);
    fill(Us.data(), Us.size(), 0.1);
    const Vec xs = Vec::Random(dx);
    const RowMat Fxu = RowMap(Fd.data(), dx, n);  // the first of the iLQR problem's models
    const Vec fcs = Vec::Zero(dx);
    mlp.linearize(ConstStack(Xs.data(), 1, dx, 1), ConstStack(Us.data(), 1, du, 1), ConstStack(Xs.data(), 1, dx, 1),
                  ConstStack(Us.data(), 1, du, 1), Stack(fk.data(), 1, dx, 1), Stack(Jk.data(), 1, dx, n));
    const Vec f0 = VecMap(fk.data(), dx);
    const RowMat J0 = RowMap(Jk.data(), dx, n);
    expect_no_alloc("DynamicsMLP::linearize (T contexts)", [&] {
      mlp.linearize(ConstStack(Xs.data(), T, dx, 1), ConstStack(Us.data(), T, du, 1), ConstStack(Xs.data(), T, dx, 1),
                    ConstStack(Us.data(), T, du, 1), Stack(fk.data(), T, dx, 1), Stack(Jk.data(), T, dx, n));
    });
    expect_no_alloc("DynamicsMLP::along_plan", [&] {
      mlp.along_plan(xs, ConstStack(Us.data(), T, 1, du), CRowMap(Fxu.data(), dx, n), fcs, f0,
                     CRowMap(J0.data(), dx, n), Stack(Fp.data(), T, dx, n), Stack(fp.data(), T, dx, 1));
    });
    std::vector<double> Xr((T + 1) * dx);
    expect_no_alloc("rollout", [&] {
      rollout(xs, ConstStack(Fp.data(), T, dx, n), ConstStack(fp.data(), T, dx, 1), ConstStack(Us.data(), T, 1, du),
              Stack(Xr.data(), T + 1, 1, dx));
    });
    expect_no_alloc("shift_along", [&] {
      shift_along(CRowMap(Fxu.data(), dx, n), fcs, ConstStack(fk.data(), T, dx, 1), ConstStack(Jk.data(), T, dx, n),
                  ConstStack(Xs.data(), T, 1, dx), ConstStack(Us.data(), T, 1, du), Stack(Fp.data(), T, dx, n),
                  Stack(fp.data(), T, dx, 1));
    });
    std::vector<ChainBody> bodies;
    std::vector<ChainJoint> joints;
    for (int b = 0; b < 7; ++b) {
      bodies.push_back({b - 1, {0.0, 0.1, 0.2}, {1.0, 0.0, 0.0, 0.0}});
      joints.push_back({b, b, b != 3, {0.0, 0.0, 0.05}, {b % 2 == 0 ? 1.0 : 0.0, b % 2 == 0 ? 0.0 : 1.0, 0.0}, 0.0});
    }
    ChainKinematics chain(bodies, joints, {{6, {0.1, 0.0, 0.0}}, {6, {0.0, 0.1, 0.0}}, {5, {0.0, 0.0, 0.1}}}, 7);
    std::vector<double> Q(T * 7), P(T * 9), Jp(T * 9 * 7);
    fill(Q.data(), Q.size(), 0.5);
    expect_no_alloc("ChainKinematics::batch", [&] {
      chain.batch(ConstStack(Q.data(), T, 1, 7), Stack(P.data(), T, 9, 1), Stack(Jp.data(), T, 9, 7));
    });
    expect_no_alloc("kinematic_rows", [&] {
      kinematic_rows(StateLayoutView{0, 7, 7, 14, 23, 9}, ConstStack(Q.data(), T, 1, 7), ConstStack(P.data(), T, 9, 1),
                     ConstStack(Jp.data(), T, 9, 7), Stack(Fp.data(), T, dx, n), Stack(fp.data(), T, dx, 1));
    });
  }

  std::printf("no-allocation check: %s\n", failures == 0 ? "every call allocation-free" : "FAILED");
  return failures == 0 ? 0 : 1;
}
