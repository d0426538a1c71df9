cmake_minimum_required(VERSION 3.20)
project(adaptmpc LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Which CPUs the core is compiled for. ON (the default for `pip install .`):
# the build machine's own (-march=native), one variant "native". OFF (what a
# wheel for other machines ships): on x86-64 three variants, the baseline
# x86-64 (SSE2), x86-64-v3 (AVX2, FMA) and x86-64-v4 (AVX-512), of which
# adaptmpc._core loads the best one the CPU supports at import; elsewhere
# (aarch64: NEON) one "generic" variant for the architecture's baseline.
option(ADAPTMPC_NATIVE "Compile the core for the build machine's CPU (-march=native)" ON)
option(ADAPTMPC_BUILD_CPP_TESTS "Build the C++ tests: allocation and kernels (not part of the wheel)" OFF)
set(ADAPTMPC_VARIANTS "" CACHE STRING
    "Override the variants built, e.g. 'x86_64_v3' (names as in cmake/variants.cmake)")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
include(cmake/variants.cmake)

set(ADAPTMPC_CORE_SOURCES
  cpp/src/lqr.cpp
  cpp/src/box_qp.cpp
  cpp/src/cost.cpp
  cpp/src/ilqr.cpp
  cpp/src/niw.cpp
  cpp/src/dense.cpp
  cpp/src/kernel_timings.cpp
  cpp/src/mlp.cpp
  cpp/src/plan_models.cpp
  cpp/src/chain.cpp
)

adaptmpc_select_variants(ADAPTMPC_SELECTED)
message(STATUS "adaptmpc core variants: ${ADAPTMPC_SELECTED}")

# One static core per variant, each compiled with its own target flags. The
# variants never share an object file or a shared library: Eigen's inline
# functions, compiled once per instruction set, must not be merged by the
# linker into one that a CPU lacks.
foreach(variant IN LISTS ADAPTMPC_SELECTED)
  adaptmpc_variant_flags(${variant} flags)
  add_library(adaptmpc_core_${variant} STATIC ${ADAPTMPC_CORE_SOURCES})
  target_include_directories(adaptmpc_core_${variant} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(adaptmpc_core_${variant} PUBLIC Eigen3::Eigen)
  # Eigen's AVX-512 kernels trip GCC's maybe-uninitialized analysis; the
  # warning is in Eigen's headers, not ours.
  target_compile_options(adaptmpc_core_${variant} PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
  target_compile_options(adaptmpc_core_${variant} PUBLIC ${flags})
endforeach()

if(ADAPTMPC_BUILD_CPP_TESTS)
  # Eigen's runtime malloc guard must be compiled into every translation unit
  # and needs assertions, so each test builds the sources itself without
  # NDEBUG, for the first selected variant's flags.
  list(GET ADAPTMPC_SELECTED 0 test_variant)
  adaptmpc_variant_flags(${test_variant} test_flags)
  add_executable(test_no_alloc cpp/tests/test_no_alloc.cpp ${ADAPTMPC_CORE_SOURCES})
  target_include_directories(test_no_alloc PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(test_no_alloc PRIVATE Eigen3::Eigen)
  target_compile_definitions(test_no_alloc PRIVATE EIGEN_RUNTIME_NO_MALLOC)
  target_compile_options(test_no_alloc PRIVATE -UNDEBUG -Wno-maybe-uninitialized ${test_flags})
  add_executable(test_solvers cpp/tests/test_solvers.cpp ${ADAPTMPC_CORE_SOURCES})
  target_include_directories(test_solvers PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(test_solvers PRIVATE Eigen3::Eigen)
  target_compile_options(test_solvers PRIVATE -UNDEBUG -Wno-maybe-uninitialized ${test_flags})
  # The kernels for the build's own vector width, and for every other width
  # (correct on any CPU that runs the build, if slow where the width is not
  # the target's).
  foreach(lanes IN ITEMS own 2 4 8)
    if(lanes STREQUAL "own")
      set(name test_kernels)
    else()
      set(name test_kernels_lanes${lanes})
    endif()
    add_executable(${name} cpp/tests/test_kernels.cpp cpp/src/dense.cpp)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
    target_link_libraries(${name} PRIVATE Eigen3::Eigen)
    target_compile_options(${name} PRIVATE -UNDEBUG -Wno-maybe-uninitialized ${test_flags})
    if(NOT lanes STREQUAL "own")
      target_compile_definitions(${name} PRIVATE ADAPTMPC_VECTOR_LANES=${lanes})
    endif()
  endforeach()
  enable_testing()
  add_test(NAME no_alloc COMMAND test_no_alloc)
  add_test(NAME solvers COMMAND test_solvers)
  foreach(name IN ITEMS test_kernels test_kernels_lanes2 test_kernels_lanes4 test_kernels_lanes8)
    add_test(NAME ${name} COMMAND ${name})
  endforeach()
endif()

if(SKBUILD)
  find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  # One extension module per variant, adaptmpc._core_<variant>, and the
  # small adaptmpc._cpu (compiled for the architecture's baseline, so it
  # runs anywhere) that tells adaptmpc._core which of them the CPU can run.
  set(cpu_table "")
  foreach(variant IN LISTS ADAPTMPC_SELECTED)
    adaptmpc_variant_flags(${variant} flags)
    adaptmpc_variant_features(${variant} "${flags}" features)
    string(JOIN " " flag_text ${flags})
    string(APPEND cpu_table "${variant}:${features}|")
    python_add_library(_core_${variant} MODULE
      cpp/bindings/module.cpp
      cpp/bindings/register_lqr.cpp
      cpp/bindings/register_cost.cpp
      cpp/bindings/register_ilqr.cpp
      cpp/bindings/register_niw.cpp
      cpp/bindings/register_mlp.cpp
      cpp/bindings/register_plan.cpp
      cpp/bindings/register_kernels.cpp
      WITH_SOABI)
    target_link_libraries(_core_${variant} PRIVATE adaptmpc_core_${variant} pybind11::headers)
    target_compile_definitions(_core_${variant} PRIVATE
      ADAPTMPC_VERSION="${SKBUILD_PROJECT_VERSION}"
      ADAPTMPC_MODULE=_core_${variant}
      ADAPTMPC_VARIANT="${variant}"
      ADAPTMPC_TARGET_FLAGS="${flag_text}"
      ADAPTMPC_TARGET_FEATURES="${features}")
    install(TARGETS _core_${variant} DESTINATION adaptmpc)
  endforeach()
  python_add_library(_cpu MODULE cpp/bindings/cpu.cpp WITH_SOABI)
  target_link_libraries(_cpu PRIVATE pybind11::headers)
  target_compile_definitions(_cpu PRIVATE ADAPTMPC_VARIANT_TABLE="${cpu_table}")
  install(TARGETS _cpu DESTINATION adaptmpc)
endif()
