# The two entry points of the project: `make demo` and `make test`. Each sets
# up everything it needs on a fresh Debian machine (system packages, a virtual
# environment, the C++ build) and is safe to run again.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMPS := $(VENV)/.stamps
CPP_SOURCES := $(shell find cpp -name '*.cpp' -o -name '*.hpp') CMakeLists.txt $(wildcard cmake/*.cmake)

.PHONY: demo test setup bench priors priors-ur5e priors-panda clean typecheck docs

demo: setup
	$(PY) -m adaptmpc demo

# The whole suite (a missing extra is an error here, not a skip: tests/extras.py),
# then the Python twin tests again under each other variant of the core.
test: setup cpp-tests typecheck docs
	ADAPTMPC_TEST_ALL=1 $(PY) -m pytest
	$(MAKE) --no-print-directory test-variants

# The documentation site (mkdocs.yml; docs/ and the API reference from the
# docstrings) into build/site, every warning an error.
docs: setup
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --quiet

# mypy --strict over the whole package, against the extension's stubs
# (configured in pyproject.toml).
typecheck: setup
	$(PY) -m mypy

bench: setup
	$(PY) bench/bench_core.py

# The shipped network priors (python/adaptmpc/priors/shipped): the standard
# prior data (collection policy 2, 960 000 transitions; its time is in
# docs/priors.md), then the three networks for each of the four hold-one-out splits
# (30 epochs, cosine schedule, no early stop or time limit, so the result does
# not depend on the machine's speed; 2-3 minutes per network), and nn1 and nn2
# on every task (nn1-all, nn2-all: the priors for tasks no hold-one-out prior
# lists). Deterministic for a seed on one machine and thread count.
TRAIN := --epochs 30 --schedule cosine --patience 100 --time-limit 0 --quiet
priors: setup
	$(PY) -m adaptmpc collect --out data --workers 2
	for arch in nn1 nn2 nn2s; do \
	  OMP_NUM_THREADS=1 $(PY) -m adaptmpc train-prior --arch $$arch --exclude all --data data \
	    --out python/adaptmpc/priors/shipped $(TRAIN) || exit 1; \
	done
	for arch in nn1 nn2; do \
	  OMP_NUM_THREADS=1 $(PY) -m adaptmpc train-prior --arch $$arch --exclude none --data data \
	    --out python/adaptmpc/priors/shipped $(TRAIN) || exit 1; \
	done

# A robot's hold-one-out nn2 priors (priors-ur5e from data-ur5e, priors-panda
# from data-panda): the prior data on the robot (its model from the 'robots'
# extra, which setup installs), half the paper's scale, then one network per
# held-out task and one on every task (nn2-all, for the new tasks), as
# docs/robot.md gives them (about an hour on 2 cores, most of it the data).
# The shipped ones (python/adaptmpc/priors/shipped/robots/<the robot's
# fingerprint>) were made so; copy them there to make new ones the robot's
# default.
robot-priors = $(PY) -m adaptmpc collect --robot $(1) --out data-$(2) --episodes-per-task 300 --free-motion 1200 \
	  --workers 2 && for split in all none; do \
	  $(PY) -m adaptmpc train-prior --arch nn2 --exclude $$split --data data-$(2) --out priors-$(2) \
	    $(TRAIN) || exit 1; \
	done
priors-ur5e: setup
	$(call robot-priors,examples/robots/ur5e.toml,ur5e)
priors-panda: setup
	$(call robot-priors,examples/robots/panda.toml,panda)

# The core's variants in the editable build: native (what the package loads
# by default) and, on x86-64, the portable wheel's baseline and those of its
# wider ones this CPU runs, x86-64-v3 (AVX2, FMA) and x86-64-v4 (AVX-512);
# elsewhere the portable generic one. ADAPTMPC_CORE picks one (make
# test-variants runs the twin tests under each).
has = grep -qw $(1) /proc/cpuinfo
VARIANTS := $(shell if [ "$$(uname -m)" = x86_64 ]; then v='native;x86_64'; \
  if $(call has,avx2) && $(call has,fma); then v="$$v;x86_64_v3"; \
    if $(call has,avx512f) && $(call has,avx512bw) && $(call has,avx512dq) && $(call has,avx512vl) \
      && $(call has,avx512cd); then v="$$v;x86_64_v4"; fi; fi; echo "$$v"; \
  else echo 'native;generic'; fi)
EDITABLE := --no-build-isolation -C 'cmake.define.ADAPTMPC_VARIANTS=$(VARIANTS)'
BUILD := $(STAMPS)/build-$(subst ;,+,$(VARIANTS))

setup: $(BUILD)

# System packages: only what is missing is installed (needs root or sudo):
# the compiler, Eigen, Python's headers and venv, and Mesa's EGL for
# offscreen rendering (MUJOCO_GL=egl).
$(STAMPS)/system:
	@missing=""; \
	command -v g++ >/dev/null || missing="$$missing build-essential"; \
	[ -f /usr/share/eigen3/cmake/Eigen3Config.cmake ] || missing="$$missing libeigen3-dev"; \
	$(PYTHON) -c 'import venv, ensurepip' 2>/dev/null || missing="$$missing python3-venv"; \
	[ -f "$$($(PYTHON) -c 'import sysconfig; print(sysconfig.get_paths()["include"])')/Python.h" ] || missing="$$missing python3-dev"; \
	ldconfig -p | grep -q 'libEGL_mesa.so.0' || missing="$$missing libegl1 libegl-mesa0 libgl1-mesa-dri"; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi
	@mkdir -p $(STAMPS) && touch $@


# The virtual environment with the build tools and every runtime and test
# dependency (torch is pinned in pyproject.toml to the CPU wheel 2.13.0).
$(STAMPS)/deps: $(STAMPS)/system pyproject.toml
	[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q scikit-build-core pybind11 cmake ninja
	$(PIP) install -q $(EDITABLE) -e '.[all,test,docs]'
	@mkdir -p $(STAMPS) && touch $@

# The extension, rebuilt incrementally (build/) when a C++ source changes.
# (its stamp names the variants: another list builds again)
$(BUILD): $(STAMPS)/deps $(CPP_SOURCES)
	$(PIP) install -q $(EDITABLE) --no-deps -e .
	@touch $@

# The C++ tests (allocation-free calls, the solvers against their formulas,
# the kernels against Eigen at every vector width), each built for the
# native target and for the portable wheel's x86-64 variants that this CPU
# runs: the baseline x86-64 and x86-64-v3 (AVX2). The AVX-512 variant needs
# an AVX-512 CPU; make test-arm runs them for aarch64.
CPP_TESTS := test_no_alloc test_solvers test_kernels test_kernels_lanes2 test_kernels_lanes4 test_kernels_lanes8
CMAKE := PATH="$(abspath $(VENV))/bin:$$PATH" cmake
# $(1): build folder, $(2): CMake arguments, $(3): a runner (qemu) or nothing
define cpp_tests_in
	$(CMAKE) -S . -B $(1) -G Ninja -DCMAKE_BUILD_TYPE=Release -DADAPTMPC_BUILD_CPP_TESTS=ON $(2) > /dev/null
	$(CMAKE) --build $(1) --target $(CPP_TESTS) > /dev/null
	@for t in $(CPP_TESTS); do $(3) ./$(1)/$$t | tail -n 1 || exit 1; done
endef

# The Python twin tests (tests/core: every core routine against its NumPy
# twin) under each variant of the core but native, which the whole suite ran.
TWIN_TESTS := tests/core
.PHONY: test-variants
test-variants: setup
	@for v in $$(echo '$(VARIANTS)' | tr ';' ' '); do \
	  [ "$$v" = native ] && continue; \
	  echo "Python twin tests, the $$v build of the core (ADAPTMPC_CORE=$$v):"; \
	  ADAPTMPC_CORE=$$v $(PY) -c "from adaptmpc import _core; assert _core.build_info()['variant'] == '$$v'" || exit 1; \
	  ADAPTMPC_CORE=$$v ADAPTMPC_TEST_ALL=1 $(PY) -m pytest -q -p no:cacheprovider $(TWIN_TESTS) || exit 1; \
	done

.PHONY: cpp-tests test-arm wheel
cpp-tests: $(STAMPS)/deps
	@echo "C++ tests, native build:"
	$(call cpp_tests_in,build/cpp-tests,-DADAPTMPC_NATIVE=ON)
	@if [ "$$(uname -m)" = x86_64 ]; then \
	  echo "C++ tests, baseline x86-64 build:"; \
	  $(MAKE) --no-print-directory cpp-tests-variant VARIANT=x86_64; \
	  if grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo; then \
	    echo "C++ tests, x86-64-v3 (AVX2) build:"; \
	    $(MAKE) --no-print-directory cpp-tests-variant VARIANT=x86_64_v3; \
	  else echo "C++ tests of the x86-64-v3 build not run: this CPU lacks AVX2 or FMA"; fi; \
	fi

.PHONY: cpp-tests-variant
cpp-tests-variant: $(STAMPS)/deps
	$(call cpp_tests_in,build/cpp-tests-$(VARIANT),-DADAPTMPC_VARIANTS=$(VARIANT))

# The C++ tests cross-compiled for aarch64 (Debian's g++-aarch64-linux-gnu)
# and run under qemu-user; installs both if missing (needs root or sudo).
$(STAMPS)/arm-tools: $(STAMPS)/system
	@missing=""; \
	command -v aarch64-linux-gnu-g++ >/dev/null || missing="$$missing g++-aarch64-linux-gnu"; \
	command -v qemu-aarch64 >/dev/null || missing="$$missing qemu-user"; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi
	@mkdir -p $(STAMPS) && touch $@

test-arm: $(STAMPS)/deps $(STAMPS)/arm-tools
	@echo "C++ tests, aarch64 build under qemu-user:"
	$(call cpp_tests_in,build/cpp-tests-arm,-DCMAKE_TOOLCHAIN_FILE=cmake/aarch64-linux-gnu.cmake -DADAPTMPC_NATIVE=OFF,qemu-aarch64 -L /usr/aarch64-linux-gnu)

# A wheel that runs on other machines (dist/): the portable build, which on
# x86-64 holds the baseline, AVX2 and AVX-512 variants of the core and loads
# the best one the CPU has.
wheel: $(STAMPS)/deps
	$(PIP) wheel --no-build-isolation --no-deps . -w dist -C cmake.define.ADAPTMPC_NATIVE=OFF -C build-dir=build/portable

clean:
	rm -rf build dist $(VENV) .pytest_cache .hypothesis .mypy_cache
