// Shared Eigen aliases and the errors the core throws. The core never sees
// Python types: arrays arrive as raw row-major buffers (NumPy's C order) and
// are viewed through Eigen maps.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>

namespace adaptmpc {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMat>;
using CRowMap = Eigen::Map<const RowMat>;
using VecMap = Eigen::Map<Vec>;
using CVecMap = Eigen::Map<const Vec>;

// Raised when no positive-definite Quu could be reached within the
// regularisation schedule. Bound to Python as a LinAlgError subclass.
class NotPositiveDefinite : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Raised for inputs that are well-typed but mathematically invalid
// (for example a covariance whose input block is not positive definite).
class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

}  // namespace adaptmpc
