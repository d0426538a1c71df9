// Checks the core's solvers against plain Eigen transcriptions of their
// formulas on random problems at the controller's sizes and at odd ones:
// the LQR backward pass (docs/method.md), the NIW posterior and the
// conditioning of a Gaussian (section 1). The Python tests hold the core to
// its NumPy twins for the build that Python loads; this test holds every
// build to the same formulas without Python, the cross-compiled aarch64
// build under qemu-user included (make test-arm).
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "adaptmpc/lqr.hpp"
#include "adaptmpc/niw.hpp"
#include "adaptmpc/simd.hpp"

using namespace adaptmpc;

namespace {

int failures = 0;
std::mt19937 gen(23);

Mat random(Eigen::Index r, Eigen::Index c, double scale = 1.0) {
  std::normal_distribution<double> normal(0.0, scale);
  Mat M(r, c);
  for (Eigen::Index i = 0; i < M.size(); ++i) M.data()[i] = normal(gen);
  return M;
}

Mat random_spd(Eigen::Index n) {
  const Mat A = random(n, n);
  return A * A.transpose() / static_cast<double>(n) + 0.5 * Mat::Identity(n, n);
}

void expect_close(const char* what, int dx, int du, const Mat& got, const Mat& want, double tol) {
  const double scale = std::max(1.0, want.cwiseAbs().maxCoeff());
  const double err = (got - want).cwiseAbs().maxCoeff() / scale;
  if (!(err <= tol)) {
    std::printf("%s (dX %d, dU %d): relative error %.3g > %.3g\n", what, dx, du, err, tol);
    ++failures;
  }
}

void check_lqr(int T, int dx, int du) {
  const int n = dx + du;
  std::vector<Mat> F(T), C(T);
  std::vector<Vec> f(T), c(T);
  std::vector<double> Fb, fb, Cb, cb;
  for (int t = 0; t < T; ++t) {
    F[t] = random(dx, n, 0.5 / std::sqrt(static_cast<double>(n)));
    f[t] = random(dx, 1);
    C[t] = random_spd(n);
    c[t] = random(n, 1);
    const RowMat Fr = F[t], Cr = C[t];
    Fb.insert(Fb.end(), Fr.data(), Fr.data() + Fr.size());
    fb.insert(fb.end(), f[t].data(), f[t].data() + dx);
    Cb.insert(Cb.end(), Cr.data(), Cr.data() + Cr.size());
    cb.insert(cb.end(), c[t].data(), c[t].data() + n);
  }
  std::vector<double> K(T * du * dx), k(T * du), Quu(T * du * du), Vxx(T * dx * dx), Vx(T * dx);
  LQRBackward solver(T, dx, du);
  const double gamma = 0.95;
  solver.run(LQRProblem{ConstStack(Fb.data(), T, dx, n), ConstStack(fb.data(), T, dx, 1),
                        ConstStack(Cb.data(), T, n, n), ConstStack(cb.data(), T, n, 1)},
             LQRSolutionView{Stack(K.data(), T, du, dx), Stack(k.data(), T, du, 1), Stack(Quu.data(), T, du, du),
                             Stack(Vxx.data(), T, dx, dx), Stack(Vx.data(), T, dx, 1)},
             gamma, 0.0);
  // A stack of the wrong size is refused, not read past.
  bool refused = false;
  try {
    solver.run(LQRProblem{ConstStack(Fb.data(), T - 1, dx, n), ConstStack(fb.data(), T, dx, 1),
                          ConstStack(Cb.data(), T, n, n), ConstStack(cb.data(), T, n, 1)},
               LQRSolutionView{Stack(K.data(), T, du, dx), Stack(k.data(), T, du, 1), Stack(Quu.data(), T, du, du),
                               Stack(Vxx.data(), T, dx, dx), Stack(Vx.data(), T, dx, 1)},
               gamma, 0.0);
  } catch (const std::invalid_argument&) {
    refused = true;
  }
  if (!refused) {
    std::printf("lqr_backward (dX %d, dU %d): accepted a stack of T - 1 models\n", dx, du);
    ++failures;
  }
  // The recursion as docs/method.md ("LQR in absolute coordinates") writes it.
  Mat V = Mat::Zero(dx, dx);
  Vec v = Vec::Zero(dx);
  for (int t = T - 1; t >= 0; --t) {
    const Mat Q = C[t] + gamma * F[t].transpose() * V * F[t];
    const Vec q = c[t] + gamma * F[t].transpose() * (v + V * f[t]);
    const Eigen::LLT<Mat> llt(Q.bottomRightCorner(du, du));
    const Mat Kt = -llt.solve(Q.bottomLeftCorner(du, dx));
    const Vec kt = -llt.solve(q.tail(du));
    V = Q.topLeftCorner(dx, dx) + Q.bottomLeftCorner(du, dx).transpose() * Kt;
    V = 0.5 * (V + V.transpose()).eval();
    v = q.head(dx) + Q.bottomLeftCorner(du, dx).transpose() * kt;
    expect_close("lqr_backward K", dx, du, Mat(CRowMap(K.data() + t * du * dx, du, dx)), Kt, 1e-9);
    expect_close("lqr_backward k", dx, du, CVecMap(k.data() + t * du, du), kt, 1e-9);
    expect_close("lqr_backward Vxx", dx, du, Mat(CRowMap(Vxx.data() + t * dx * dx, dx, dx)), V, 1e-9);
    expect_close("lqr_backward Vx", dx, du, CVecMap(Vx.data() + t * dx, dx), v, 1e-9);
    expect_close("lqr_backward Quu", dx, du, Mat(CRowMap(Quu.data() + t * du * du, du, du)),
                 Q.bottomRightCorner(du, du), 1e-9);
  }
}

void check_estimator_parts(int dx, int du) {
  const int n = dx + du, d = 2 * dx + du;
  const Mat S_hat = random_spd(d), Phi = random_spd(d) * 2.0;
  const Vec mu_hat = random(d, 1), mu0 = random(d, 1);
  const double N = 3.5, m = 1.5, n0 = 2.0, ridge = 1e-6;
  Vec mu(d);
  Mat Sigma(d, d);
  niw_map(mu_hat, S_hat, N, Phi, mu0, m, n0, mu, Sigma);
  const Vec e = mu_hat - mu0;
  const Mat Sigma_want = (Phi + N * S_hat + (N * m / (N + m)) * e * e.transpose()) / (N + n0);
  expect_close("niw_map Sigma", dx, du, Sigma, Sigma_want, 1e-12);
  expect_close("niw_map mu", dx, du, mu, (m * mu0 + N * mu_hat) / (m + N), 1e-12);

  GaussianConditioner cond(d, n);
  Mat Fxu_T(n, dx), F(dx, dx);
  Vec fc(dx);
  cond.condition(mu, Sigma, ridge, Fxu_T, fc, F);
  const Mat Saa = Sigma.topLeftCorner(n, n) + ridge * Mat::Identity(n, n);
  const Mat Fxu = Saa.llt().solve(Sigma.bottomLeftCorner(dx, n).transpose()).transpose();
  expect_close("condition Fxu", dx, du, Fxu_T.transpose(), Fxu, 1e-9);
  expect_close("condition fc", dx, du, fc, mu.tail(dx) - Fxu * mu.head(n), 1e-9);
  expect_close("condition F", dx, du, F, Sigma.bottomRightCorner(dx, dx) - Fxu * Saa * Fxu.transpose(), 1e-9);
}

}  // namespace

int main() {
  check_lqr(15, 32, 7);  // the arm's sizes
  for (int dx : {1, 3, 6, 9, 17}) {
    for (int du : {1, 2, 5}) {
      check_lqr(4, dx, du);
      check_estimator_parts(dx, du);
    }
  }
  check_estimator_parts(32, 7);
  std::printf("solvers against their formulas (%d-double vectors): %s\n", simd::kLanes,
              failures == 0 ? "all agree" : "FAILED");
  return failures == 0 ? 0 : 1;
}
