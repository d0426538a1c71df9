// Small dense kernels for the sizes of the core (tens of rows), where plain
// column- or row-oriented loops beat Eigen's dynamic-size kernels.
#pragma once

#include "adaptmpc/types.hpp"

namespace adaptmpc {

// Copies the lower triangle of a square matrix onto the upper one.
void mirror_lower(Eigen::Ref<Mat> A);

// Averages the two triangles of a square matrix.
void symmetrise(Eigen::Ref<Mat> A);

// In-place Cholesky A = L L^T of the lower triangle of a column-major A;
// returns false when A is not positive definite.
bool cholesky_lower(Mat& A);

// W <- L^{-1} W and W <- L^{-T} W for a row-major W, with L the lower
// triangle of a column-major matrix.
void forward_substitute(const Mat& L, RowMat& W);
void back_substitute(const Mat& L, RowMat& W);

}  // namespace adaptmpc
