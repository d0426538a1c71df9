# The two entry points of the project: `make demo` and `make test`. Each sets
# up everything it needs on a fresh Debian machine (system packages, a virtual
# environment, the C++ build) and is safe to run again.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMPS := $(VENV)/.stamps
CPP_SOURCES := $(shell find cpp -name '*.cpp' -o -name '*.hpp') CMakeLists.txt

.PHONY: demo test setup bench priors clean typecheck

demo: setup
	$(PY) -m adaptmpc demo

test: setup cpp-tests typecheck
	$(PY) -m pytest

# mypy --strict over the whole package, against the extension's stubs
# (configured in pyproject.toml).
typecheck: setup
	$(PY) -m mypy

bench: setup
	$(PY) bench/bench_core.py

# The shipped network priors (python/adaptmpc/priors/shipped): the standard
# prior data (collection policy 2, 960 000 transitions: about 17 minutes on 2
# cores), then the three networks for each of the four hold-one-out splits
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

setup: $(STAMPS)/build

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
	$(PIP) install -q --no-build-isolation -e '.[all,test]'
	@mkdir -p $(STAMPS) && touch $@

# The extension, rebuilt incrementally (build/) when a C++ source changes.
$(STAMPS)/build: $(STAMPS)/deps $(CPP_SOURCES)
	$(PIP) install -q --no-build-isolation --no-deps -e .
	@touch $@

.PHONY: cpp-tests
cpp-tests: $(STAMPS)/deps
	PATH="$(abspath $(VENV))/bin:$$PATH" cmake -S . -B build/cpp-tests -G Ninja \
	  -DCMAKE_BUILD_TYPE=Release -DADAPTMPC_BUILD_CPP_TESTS=ON > /dev/null
	PATH="$(abspath $(VENV))/bin:$$PATH" cmake --build build/cpp-tests --target test_no_alloc test_kernels
	./build/cpp-tests/test_no_alloc
	./build/cpp-tests/test_kernels

clean:
	rm -rf build $(VENV) .pytest_cache .hypothesis .mypy_cache
