#include "adaptmpc/kernel_timings.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <random>

#include "adaptmpc/dense.hpp"

namespace adaptmpc {

namespace {

using Clock = std::chrono::steady_clock;

// Keeps the compiler from dropping a result that is never read.
inline void keep(const double* p) { asm volatile("" : : "r"(p) : "memory"); }

template <typename Fn>
double median_ns(int repeats, Fn&& fn) {
  for (int i = 0; i < std::max(10, repeats / 10); ++i) fn();
  std::vector<double> t(static_cast<std::size_t>(repeats));
  for (auto& ti : t) {
    const auto start = Clock::now();
    fn();
    ti = std::chrono::duration<double, std::nano>(Clock::now() - start).count();
  }
  std::nth_element(t.begin(), t.begin() + repeats / 2, t.end());
  return t[static_cast<std::size_t>(repeats / 2)];
}

Mat random(Eigen::Index r, Eigen::Index c, std::mt19937& gen) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Mat M(r, c);
  for (Eigen::Index i = 0; i < M.size(); ++i) M.data()[i] = normal(gen);
  return M;
}

}  // namespace

std::vector<KernelTiming> time_kernels(int repeats) {
  const int dx = 32, du = 7, n = dx + du;
  std::mt19937 gen(3);
  std::vector<KernelTiming> out;
  auto add = [&](const char* name, const char* where, double ours, double eigen) {
    out.push_back(KernelTiming{name, where, ours, eigen});
  };

  const Mat A = random(dx, dx, gen);
  const Mat Vxx = A * A.transpose();
  const RowMat F = random(dx, n, gen);
  Mat VF(dx, n), Q(n, n);
  add("product 32x32 @ 32x39", "backward passes: gamma Vxx' F",
      median_ns(repeats, [&] {
        small_product(dx, n, dx, 0.95, Vxx.data(), dx, F.data(), n, 1, false, VF.data(), dx);
        keep(VF.data());
      }),
      median_ns(repeats, [&] {
        VF.noalias() = 0.95 * Vxx * F;
        keep(VF.data());
      }));
  add("upper triangle of 39x32 @ 32x39", "backward passes: Q = F^T (gamma Vxx' F)",
      median_ns(repeats, [&] {
        small_product_upper(n, dx, 1.0, F.data(), n, VF.data(), 1, dx, false, Q.data(), n);
        keep(Q.data());
      }),
      median_ns(repeats, [&] {
        Q.triangularView<Eigen::Upper>() = F.transpose() * VF;
        keep(Q.data());
      }));
  const RowMat K = random(du, dx, gen);
  Mat Vt = Vxx;
  add("upper triangle of 32x7 @ 7x32, +=", "backward passes: Vxx += Qxu K",
      median_ns(repeats, [&] {
        small_product_upper(dx, du, 1.0, Q.data() + static_cast<std::ptrdiff_t>(dx) * n, n, K.data(), dx, 1, true,
                            Vt.data(), dx);
        keep(Vt.data());
      }),
      median_ns(repeats, [&] {
        Vt.triangularView<Eigen::Upper>() += Q.topRightCorner(dx, du) * K;
        keep(Vt.data());
      }));
  const Mat Qinv = random(du, du, gen);
  RowMat Kout(du, dx);
  add("product 32x7 @ 7x7", "LQR gains: K^T = -Qxu Quu^-1",
      median_ns(repeats, [&] {
        small_product(dx, du, du, -1.0, Q.data() + static_cast<std::ptrdiff_t>(dx) * n, n, Qinv.data(), 1, du, false,
                      Kout.data(), dx);
        keep(Kout.data());
      }),
      median_ns(repeats, [&] {
        Kout.transpose().noalias() = -Q.topRightCorner(dx, du) * Qinv;
        keep(Kout.data());
      }));

  const int d = 2 * dx + du;
  const Mat B = random(d, d, gen);
  const Mat S = B * B.transpose() / d + Mat::Identity(d, d);
  const Mat Saa = S.topLeftCorner(n, n);
  Mat L = Saa;
  Eigen::LLT<Mat> llt(n);
  add("Cholesky 39x39", "estimator: the [x; u] block, three a step",
      median_ns(repeats, [&] {
        L = Saa;
        cholesky_lower(L);
        keep(L.data());
      }),
      median_ns(repeats, [&] {
        llt.compute(Saa);
        keep(llt.matrixLLT().data());
      }));
  L = Saa;
  cholesky_lower(L);
  const RowMat W0 = S.bottomLeftCorner(dx, n).transpose();
  RowMat W = W0;
  Mat Wc = W0;
  add("forward substitution 39x39, 32 columns", "estimator: L^-1 Sigma_ab",
      median_ns(repeats, [&] {
        W = W0;
        forward_substitute(L, W);
        keep(W.data());
      }),
      median_ns(repeats, [&] {
        Wc = W0;
        L.triangularView<Eigen::Lower>().solveInPlace(Wc);
        keep(Wc.data());
      }));
  add("back substitution 39x39, 32 columns", "estimator: L^-T (L^-1 Sigma_ab)",
      median_ns(repeats, [&] {
        W = W0;
        back_substitute(L, W);
        keep(W.data());
      }),
      median_ns(repeats, [&] {
        Wc = W0;
        L.triangularView<Eigen::Lower>().transpose().solveInPlace(Wc);
        keep(Wc.data());
      }));
  Mat Fc(dx, dx);
  const Mat Sbb = S.bottomRightCorner(dx, dx);
  add("upper triangle of 32x39 @ 39x32, -=", "estimator: Sigma_bb - W^T W",
      median_ns(repeats, [&] {
        Fc = Sbb;
        small_product_upper(dx, n, -1.0, W.data(), dx, W.data(), dx, 1, true, Fc.data(), dx);
        keep(Fc.data());
      }),
      median_ns(repeats, [&] {
        Fc = Sbb;
        Fc.triangularView<Eigen::Upper>() -= W.transpose() * W;
        keep(Fc.data());
      }));
  const Vec r0 = random(n, 1, gen);
  Vec r = r0;
  llt.compute(Saa);
  add("Cholesky solve 39x39, one vector", "estimator: each model's prediction",
      median_ns(repeats, [&] {
        r = r0;
        cholesky_solve(L, r);
        keep(r.data());
      }),
      median_ns(repeats, [&] {
        r = r0;
        llt.solveInPlace(r);
        keep(r.data());
      }));
  return out;
}

}  // namespace adaptmpc
