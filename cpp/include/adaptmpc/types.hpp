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

// Raised when a covariance that must be positive definite is not: a
// degenerate or indefinite Gaussian model, a numerical failure that a control
// loop can recover from (fall back to another model). Bound to Python as
// DegenerateCovarianceError, a numpy.linalg.LinAlgError.
class DegenerateCovariance : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace adaptmpc
