// Shared Eigen aliases and the errors the core throws. The core never sees
// Python types: arrays arrive as raw row-major buffers (NumPy's C order) and
// are viewed through Eigen maps.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace adaptmpc {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMat>;
using CRowMap = Eigen::Map<const RowMat>;
using VecMap = Eigen::Map<Vec>;
using CVecMap = Eigen::Map<const Vec>;

// `count` matrices of rows x cols, each row-major, one after another, or one
// matrix read at every index (`repeated`): a horizon's worth of models,
// costs or gains as they cross the boundary, with their sizes, so that a
// solver can refuse a stack of the wrong shape instead of reading past it.
// Scalar is double (written by the solver) or const double (read).
template <typename Scalar>
class MatrixStack {
 public:
  using Plain = Eigen::Matrix<std::remove_const_t<Scalar>, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using MapType = Eigen::Map<std::conditional_t<std::is_const_v<Scalar>, const Plain, Plain>>;

  MatrixStack(Scalar* data, int count, int rows, int cols, bool repeated = false)
      : data_(data), count_(count), rows_(rows), cols_(cols),
        stride_(repeated ? 0 : static_cast<std::ptrdiff_t>(rows) * cols) {}

  int count() const { return count_; }
  int rows() const { return rows_; }
  int cols() const { return cols_; }
  bool repeated() const { return stride_ == 0; }
  Scalar* data(int t) const { return data_ + t * stride_; }
  MapType operator[](int t) const { return MapType(data(t), rows_, cols_); }

  // Throws std::invalid_argument, naming `what`, unless the stack holds
  // `count` matrices (or one repeated) of rows x cols.
  void expect(const char* what, int count, int rows, int cols) const {
    if (data_ == nullptr || rows_ != rows || cols_ != cols || (!repeated() && count_ != count))
      throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(count) + " of " +
                                  std::to_string(rows) + " x " + std::to_string(cols) + ", got " +
                                  std::to_string(count_) + " of " + std::to_string(rows_) + " x " +
                                  std::to_string(cols_));
  }

 private:
  Scalar* data_;
  int count_, rows_, cols_;
  std::ptrdiff_t stride_;
};

using ConstStack = MatrixStack<const double>;
using Stack = MatrixStack<double>;

// Raised when no positive-definite Quu could be reached within the
// regularisation schedule. Bound to Python as a LinAlgError subclass.
class NotPositiveDefinite : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Raised when a covariance that must be positive definite is not: a
// degenerate or indefinite Gaussian model, a numerical failure that a control
// loop can recover from (fall back to another model). Bound to Python as
// DegenerateCovarianceError, a numpy.linalg.LinAlgError.
class DegenerateCovariance : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace adaptmpc
