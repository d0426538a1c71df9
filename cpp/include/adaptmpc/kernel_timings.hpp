// Times the core's dense kernels (dense.hpp) against Eigen's own routines
// for the same operation, at the calls the backward passes and the
// estimator make (dX = 32, dU = 7), on the CPU and build at hand. For
// bench/bench_core.py, which prints the table: a kernel is kept only where
// it beats Eigen on every target.
#pragma once

#include <string>
#include <vector>

namespace adaptmpc {

struct KernelTiming {
  std::string name;   // the operation and its sizes
  std::string where;  // the call that makes it
  double ours_ns;     // median over the repeats
  double eigen_ns;
};

std::vector<KernelTiming> time_kernels(int repeats);

}  // namespace adaptmpc
