"""The choice of the compiled core's variant (adaptmpc._variants): the best
one the CPU runs, ADAPTMPC_CORE to force one, and a clear ImportError for a
build made for another CPU; and the build description the benchmarks print."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from adaptmpc import _core, _cpu
from adaptmpc._variants import ENV, CoreVariantError, choose, missing_features
from adaptmpc.build import BuildInfo, build_info

V3 = ["sse3", "ssse3", "sse4.1", "sse4.2", "popcnt", "avx", "avx2", "fma", "bmi", "bmi2"]
V4 = V3 + ["avx512f", "avx512vl", "avx512bw", "avx512dq", "avx512cd"]
PORTABLE = {"x86_64": [], "x86_64_v3": V3, "x86_64_v4": V4}


def test_the_widest_variant_the_cpu_runs_is_chosen():
    assert choose(PORTABLE, V4) == "x86_64_v4"
    assert choose(PORTABLE, V3) == "x86_64_v3"
    assert choose(PORTABLE, V3[:5]) == "x86_64"  # SSE4.2 but no AVX2
    assert choose(PORTABLE, []) == "x86_64"
    assert choose({"generic": []}, []) == "generic"


def test_a_native_build_is_its_only_variant():
    assert choose({"native": V3}, V4) == "native"


def test_a_forced_variant_must_be_built_and_runnable():
    assert choose(PORTABLE, V4, forced="x86_64") == "x86_64"
    with pytest.raises(CoreVariantError, match=r"ADAPTMPC_CORE='x86_64_v9'.*\['x86_64', 'x86_64_v3', 'x86_64_v4'\]"):
        choose(PORTABLE, V4, forced="x86_64_v9")
    with pytest.raises(CoreVariantError, match="this CPU lacks avx512bw, avx512cd, avx512dq, avx512f, avx512vl"):
        choose(PORTABLE, V3, forced="x86_64_v4")


def test_a_build_for_another_cpu_is_refused_with_the_reason():
    with pytest.raises(CoreVariantError, match=r"native needs avx2, fma.*pip install \."):
        choose({"native": ["avx", "avx2", "fma"]}, ["avx"])
    with pytest.raises(CoreVariantError, match="no compiled core"):
        choose({}, V3)
    assert issubclass(CoreVariantError, ImportError)
    assert missing_features(["b", "a", "c"], ["c"]) == ["a", "b"]


def test_the_loaded_variant_runs_on_this_cpu():
    info = build_info()
    assert isinstance(info, BuildInfo)
    assert info.variant in info.variants == tuple(sorted(_cpu.variants))
    assert set(info.target_features) <= set(info.cpu_features)
    assert list(info.target_features) == list(_cpu.variants[info.variant])
    assert info.vector_lanes in (2, 4, 8)
    assert info.product_block[0] % info.vector_lanes == 0
    assert info.variant in info.summary() and _core.build_info()["variant"] == info.variant


def run_import(env_value: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, ENV: env_value}
    return subprocess.run([sys.executable, "-c", "import adaptmpc.core as c; print(c._core.build_info()['variant'])"],
                          env=env, capture_output=True, text=True, timeout=120)


def test_adaptmpc_core_picks_or_refuses_a_variant():
    loaded = build_info().variant
    ok = run_import(loaded)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == loaded
    bad = run_import("no_such_variant")
    assert bad.returncode != 0
    assert "CoreVariantError: ADAPTMPC_CORE='no_such_variant': this install has the core variants" in bad.stderr
