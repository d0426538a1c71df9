// The private extension module adaptmpc._core_<variant>: the core compiled
// for one set of CPUs (see CMakeLists.txt). Users import adaptmpc.core, the
// typed Python layer; adaptmpc._core loads the variant this CPU runs best.
// Every type and exception is local to the module, so that two variants
// may be loaded side by side (a benchmark comparing them).
#include <pybind11/pybind11.h>

#include <Eigen/Core>

#include "adaptmpc/simd.hpp"
#include "adaptmpc/types.hpp"

namespace py = pybind11;

namespace adaptmpc::bind {
void register_lqr(py::module_& m);
void register_cost(py::module_& m);
void register_ilqr(py::module_& m);
void register_niw(py::module_& m);
void register_mlp(py::module_& m);
void register_plan(py::module_& m);
void register_kernels(py::module_& m);
}  // namespace adaptmpc::bind

#ifndef ADAPTMPC_MODULE
#define ADAPTMPC_MODULE _core_native
#define ADAPTMPC_VARIANT "native"
#define ADAPTMPC_TARGET_FLAGS ""
#define ADAPTMPC_TARGET_FEATURES ""
#endif

namespace {

std::string compiler() {
#if defined(__clang__)
  return std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  return std::string("gcc ") + __VERSION__;
#else
  return "unknown";
#endif
}

}  // namespace

PYBIND11_MODULE(ADAPTMPC_MODULE, m) {
  m.doc() = "adaptmpc C++ core: LQR/iLQR solver and the online NIW dynamics estimator";
  m.attr("__version__") = ADAPTMPC_VERSION;
  auto linalg = py::module_::import("numpy.linalg");
  // Numerical failures are LinAlgErrors; bad arguments are ValueErrors,
  // raised by the checks before any work.
  py::register_local_exception<adaptmpc::NotPositiveDefinite>(m, "NotPositiveDefiniteError",
                                                               linalg.attr("LinAlgError"));
  py::register_local_exception<adaptmpc::DegenerateCovariance>(m, "DegenerateCovarianceError",
                                                                linalg.attr("LinAlgError"));
  adaptmpc::bind::register_lqr(m);
  adaptmpc::bind::register_cost(m);
  adaptmpc::bind::register_ilqr(m);
  adaptmpc::bind::register_niw(m);
  adaptmpc::bind::register_mlp(m);
  adaptmpc::bind::register_plan(m);
  adaptmpc::bind::register_kernels(m);
  m.def(
      "build_info",
      [] {
        py::dict info;
        info["variant"] = ADAPTMPC_VARIANT;
        info["target_flags"] = ADAPTMPC_TARGET_FLAGS;
        info["target_features"] = ADAPTMPC_TARGET_FEATURES;
        info["compiler"] = compiler();
        info["eigen"] = std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                        std::to_string(EIGEN_MINOR_VERSION);
        info["eigen_simd"] = Eigen::SimdInstructionSetsInUse();
        info["vector_lanes"] = adaptmpc::simd::kLanes;
        info["product_block"] = py::make_tuple(adaptmpc::simd::kProductRowVectors * adaptmpc::simd::kLanes,
                                               adaptmpc::simd::kProductColumns);
        return info;
      },
      "How this variant of the core was built: its name, the compiler's target flags and the instruction sets "
      "they enable, the compiler, Eigen's version and the SIMD instruction sets it uses, the kernels' vector "
      "width in doubles and their register block (rows, columns).");
}
