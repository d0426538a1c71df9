// Argument checking shared by the binding files: every array is checked for
// shape and finiteness, with the argument's name in the message, before any
// numerical work starts.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <initializer_list>
#include <string>

#include "adaptmpc/types.hpp"

namespace adaptmpc::bind {

namespace py = pybind11;

// C-contiguous float64; other real dtypes are converted by pybind11.
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

template <typename It>
std::string tuple_string(It begin, It end) {
  std::string s = "(";
  std::size_t count = 0;
  for (It it = begin; it != end; ++it, ++count) s += (count ? ", " : "") + std::to_string(*it);
  return s + (count == 1 ? ",)" : ")");
}

inline std::string shape_string(const py::array& a) {
  return tuple_string(a.shape(), a.shape() + a.ndim());
}

inline std::string dims_string(std::initializer_list<py::ssize_t> dims) {
  return tuple_string(dims.begin(), dims.end());
}

// `what` names the symbolic shape, e.g. "(T, dX, dX+dU)".
inline void expect_shape(const py::array& a, const char* name, const char* what,
                         std::initializer_list<py::ssize_t> dims) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(dims.size());
  py::ssize_t i = 0;
  for (auto d : dims) {
    if (!ok) break;
    ok = a.shape(i++) == d;
  }
  if (!ok) {
    throw py::value_error(std::string(name) + " must have shape " + what + " = " +
                          dims_string(dims) + ", got " + shape_string(a));
  }
}

inline void expect_ndim(const py::array& a, const char* name, const char* what, py::ssize_t ndim) {
  if (a.ndim() != ndim) {
    throw py::value_error(std::string(name) + " must have shape " + what + ", got " +
                          shape_string(a));
  }
}

inline void expect_finite(const Array& a, const char* name) {
  // 0 * x is NaN exactly when x is NaN or inf, and Eigen vectorises the sum.
  const Eigen::Map<const Eigen::ArrayXd> v(a.data(), a.size());
  if (std::isnan((v * 0.0).sum())) throw py::value_error(std::string(name) + " contains NaN or inf");
}

inline void expect_nonneg(double v, const char* name) {
  if (!(v >= 0.0 && std::isfinite(v)))
    throw py::value_error(std::string(name) + " must be finite and >= 0, got " + std::to_string(v));
}

inline void expect_positive(double v, const char* name) {
  if (!(v > 0.0 && std::isfinite(v)))
    throw py::value_error(std::string(name) + " must be finite and > 0, got " + std::to_string(v));
}

// The largest |entry| of a, after checking in the same pass that every
// entry is finite (NaN or inf raise naming the argument).
inline double expect_finite_max_abs(const Array& a, const char* name) {
  const double* p = a.data();
  const py::ssize_t n = a.size();
  double m0 = 0.0, m1 = 0.0, z = 0.0;
  py::ssize_t i = 0;
  for (; i + 1 < n; i += 2) {
    m0 = std::max(m0, std::abs(p[i]));
    m1 = std::max(m1, std::abs(p[i + 1]));
    z += p[i] * 0.0 + p[i + 1] * 0.0;  // NaN exactly when an entry is NaN or inf
  }
  for (; i < n; ++i) {
    m0 = std::max(m0, std::abs(p[i]));
    z += p[i] * 0.0;
  }
  if (std::isnan(z)) throw py::value_error(std::string(name) + " contains NaN or inf");
  return std::max(m0, m1);
}

// A square array whose two triangles agree to round-off: relative 1e-8 of
// max_abs, its largest |entry|. The comparison walks 8 x 8 tiles against
// their mirror tiles, so that the strided side of each comparison reuses the
// cache lines of the tile.
inline void expect_symmetric(const Array& a, const char* name, double max_abs) {
  const py::ssize_t n = a.shape(0);
  const double* p = a.data();
  const double tol = 1e-8 * max_abs;
  bool ok = true;
  constexpr py::ssize_t B = 8;
  for (py::ssize_t i0 = 0; i0 < n && ok; i0 += B) {
    const py::ssize_t i1 = std::min(n, i0 + B);
    for (py::ssize_t j0 = 0; j0 <= i0 && ok; j0 += B) {
      const py::ssize_t j1 = std::min(n, j0 + B);
      double worst = 0.0;
      for (py::ssize_t i = i0; i < i1; ++i)
        for (py::ssize_t j = j0; j < std::min(j1, i); ++j)
          worst = std::max(worst, std::abs(p[i * n + j] - p[j * n + i]));
      ok = worst <= tol;
    }
  }
  if (ok) return;
  for (py::ssize_t i = 0; i < n; ++i)
    for (py::ssize_t j = i + 1; j < n; ++j)
      if (std::abs(p[i * n + j] - p[j * n + i]) > tol)
        throw py::value_error(std::string(name) + " must be symmetric; entries (" +
                              std::to_string(i) + ", " + std::to_string(j) + ") and (" +
                              std::to_string(j) + ", " + std::to_string(i) + ") differ");
}

inline void expect_symmetric(const Array& a, const char* name) {
  expect_symmetric(a, name, Eigen::Map<const Eigen::ArrayXd>(a.data(), a.size()).abs().maxCoeff());
}

// A finite symmetric n x n array (a covariance), checked in two passes.
inline void expect_finite_symmetric(const Array& a, const char* name) {
  expect_symmetric(a, name, expect_finite_max_abs(a, name));
}

// Marks a core object busy for the guard's lifetime, or throws (a Python
// RuntimeError) when it already is: the calls that release the GIL may run
// in several threads at once, each on its own object; one object used by
// two threads at once is refused rather than serialised behind a lock, so a
// control loop never waits on something it did not ask for.
class BusyGuard {
 public:
  BusyGuard(std::atomic<bool>& busy, const char* what) : busy_(busy) {
    if (busy_.exchange(true))
      throw std::runtime_error(std::string("this ") + what +
                               " is in use by another thread; give each thread its own");
  }
  ~BusyGuard() { busy_.store(false); }
  BusyGuard(const BusyGuard&) = delete;
  BusyGuard& operator=(const BusyGuard&) = delete;

 private:
  std::atomic<bool>& busy_;
};

inline Array new_array(std::initializer_list<py::ssize_t> dims) {
  return Array(std::vector<py::ssize_t>(dims));
}

inline Array to_array(const Mat& M) {
  Array a = new_array({M.rows(), M.cols()});
  RowMap(a.mutable_data(), M.rows(), M.cols()) = M;
  return a;
}

inline Array to_array(const Vec& v) {
  Array a = new_array({v.size()});
  VecMap(a.mutable_data(), v.size()) = v;
  return a;
}

// A (n,) array of finite entries, returned as given.
inline Array checked_vec(Array a, const char* name, const char* what, py::ssize_t n) {
  expect_shape(a, name, what, {n});
  expect_finite(a, name);
  return a;
}

inline CRowMap row_map(const Array& a, py::ssize_t rows, py::ssize_t cols) {
  return CRowMap(a.data(), rows, cols);
}

inline CVecMap vec_map(const Array& a) { return CVecMap(a.data(), a.size()); }

// The (P, 3) targets of P points, finite.
inline RowMat checked_targets(Array targets, py::ssize_t P) {
  expect_shape(targets, "targets", "(P, 3)", {P, 3});
  expect_finite(targets, "targets");
  return row_map(targets, P, 3);
}

}  // namespace adaptmpc::bind
