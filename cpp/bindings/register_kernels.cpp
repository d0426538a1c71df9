// Binding of the kernel timings (kernel_timings.hpp), private: for
// bench/bench_core.py.
#include <pybind11/pybind11.h>

#include "adaptmpc/kernel_timings.hpp"

namespace py = pybind11;

namespace adaptmpc::bind {

void register_kernels(py::module_& m) {
  m.def(
      "_kernel_timings",
      [](int repeats) {
        if (repeats < 1) throw py::value_error("repeats must be >= 1, got " + std::to_string(repeats));
        std::vector<KernelTiming> timings;
        {
          py::gil_scoped_release release;
          timings = time_kernels(repeats);
        }
        py::list out;
        for (const auto& t : timings) out.append(py::make_tuple(t.name, t.where, t.ours_ns, t.eigen_ns));
        return out;
      },
      py::arg("repeats") = 2000,
      "Median nanoseconds of each dense kernel and of Eigen's routine for the same operation, at the core's "
      "sizes: a list of (operation, where the core calls it, ours, Eigen's).");
}

}  // namespace adaptmpc::bind
