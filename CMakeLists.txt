cmake_minimum_required(VERSION 3.20)
project(adaptmpc LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Tuning for the build machine's CPU (AVX2/AVX-512, FMA) roughly halves the
# planner's time. It is on by default because the package is normally built
# where it runs; turn it off to build a wheel for other machines.
option(ADAPTMPC_NATIVE "Compile the core for the build machine's CPU (-march=native)" ON)
option(ADAPTMPC_BUILD_CPP_TESTS "Build the C++ tests: allocation and kernels (not part of the wheel)" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

set(ADAPTMPC_CORE_SOURCES
  cpp/src/lqr.cpp
  cpp/src/box_qp.cpp
  cpp/src/cost.cpp
  cpp/src/ilqr.cpp
  cpp/src/niw.cpp
  cpp/src/dense.cpp
)
add_library(adaptmpc_core STATIC ${ADAPTMPC_CORE_SOURCES})
target_include_directories(adaptmpc_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_link_libraries(adaptmpc_core PUBLIC Eigen3::Eigen)
# Eigen's AVX-512 kernels trip GCC's maybe-uninitialized analysis; the
# warning is in Eigen's headers, not ours.
target_compile_options(adaptmpc_core PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
if(ADAPTMPC_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag("-march=native" ADAPTMPC_HAS_MARCH_NATIVE)
  if(ADAPTMPC_HAS_MARCH_NATIVE)
    target_compile_options(adaptmpc_core PUBLIC -march=native)
  endif()
endif()

if(ADAPTMPC_BUILD_CPP_TESTS)
  # Eigen's runtime malloc guard must be compiled into every translation unit
  # and needs assertions, so the test builds the sources itself without NDEBUG.
  add_executable(test_no_alloc cpp/tests/test_no_alloc.cpp ${ADAPTMPC_CORE_SOURCES})
  target_include_directories(test_no_alloc PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(test_no_alloc PRIVATE Eigen3::Eigen)
  target_compile_definitions(test_no_alloc PRIVATE EIGEN_RUNTIME_NO_MALLOC)
  target_compile_options(test_no_alloc PRIVATE -UNDEBUG -Wno-maybe-uninitialized)
  add_executable(test_kernels cpp/tests/test_kernels.cpp ${ADAPTMPC_CORE_SOURCES})
  target_include_directories(test_kernels PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(test_kernels PRIVATE Eigen3::Eigen)
  target_compile_options(test_kernels PRIVATE -UNDEBUG -Wno-maybe-uninitialized)
  if(ADAPTMPC_NATIVE AND ADAPTMPC_HAS_MARCH_NATIVE)
    target_compile_options(test_kernels PRIVATE -march=native)
  endif()
  enable_testing()
  add_test(NAME no_alloc COMMAND test_no_alloc)
  add_test(NAME kernels COMMAND test_kernels)
endif()

if(SKBUILD)
  find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  python_add_library(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/register_lqr.cpp
    cpp/bindings/register_ilqr.cpp
    cpp/bindings/register_niw.cpp
    WITH_SOABI)
  target_link_libraries(_core PRIVATE adaptmpc_core pybind11::headers)
  target_compile_definitions(_core PRIVATE ADAPTMPC_VERSION="${SKBUILD_PROJECT_VERSION}")
  install(TARGETS _core DESTINATION adaptmpc)
endif()
