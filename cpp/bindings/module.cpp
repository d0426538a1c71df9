// The private extension module adaptmpc._core. Users import adaptmpc.core,
// the typed Python layer over it.
#include <pybind11/pybind11.h>

#include "adaptmpc/types.hpp"

namespace py = pybind11;

namespace adaptmpc::bind {
void register_lqr(py::module_& m);
void register_ilqr(py::module_& m);
void register_niw(py::module_& m);
}  // namespace adaptmpc::bind

PYBIND11_MODULE(_core, m) {
  m.doc() = "adaptmpc C++ core: LQR/iLQR solver and the online NIW dynamics estimator";
  m.attr("__version__") = ADAPTMPC_VERSION;
  auto linalg = py::module_::import("numpy.linalg");
  // Numerical failures are LinAlgErrors; bad arguments are ValueErrors,
  // raised by the checks before any work.
  py::register_exception<adaptmpc::NotPositiveDefinite>(m, "NotPositiveDefiniteError",
                                                         linalg.attr("LinAlgError"));
  py::register_exception<adaptmpc::DegenerateCovariance>(m, "DegenerateCovarianceError",
                                                          linalg.attr("LinAlgError"));
  adaptmpc::bind::register_lqr(m);
  adaptmpc::bind::register_ilqr(m);
  adaptmpc::bind::register_niw(m);
}
