"""The compiled core's variants (adaptmpc._variants, adaptmpc.build): the
best one the CPU runs, ADAPTMPC_CORE to force one, and a clear ImportError
for a build made for another CPU; the build description the benchmarks
print; a variant refused under the ``adaptmpc`` command is one line and exit
status 2; and each variant's recorded needs list every instruction set its
target flags let the compiler use (so a CPU that lacks one is refused at
import, not ended by an illegal instruction)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from adaptmpc import _core, _cpu
from adaptmpc._variants import ENV, CoreVariantError, choose, missing_features
from adaptmpc.build import BuildInfo, build_info

ROOT = Path(__file__).resolve().parents[2]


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


# --------------------------------------------------------------- under the command


SCRIPT = Path(sys.executable).with_name("adaptmpc")


def run(argv: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != "ADAPTMPC_TRACEBACK"}
    return subprocess.run(argv, env={**environ, **env}, capture_output=True, text=True, timeout=300, check=False)


COMMANDS = [pytest.param([sys.executable, "-m", "adaptmpc"], id="python -m adaptmpc"),
            pytest.param([sys.executable, "-madaptmpc"], id="python -madaptmpc"),
            pytest.param([str(SCRIPT)], id="adaptmpc script",
                         marks=pytest.mark.skipif(not SCRIPT.exists(), reason="no adaptmpc script beside Python"))]


@pytest.mark.parametrize("command", COMMANDS)
def test_a_refused_variant_under_the_command_is_one_line_and_status_2(command):
    out = run([*command, "methods"], ADAPTMPC_CORE="garbage")
    assert out.returncode == 2, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("adaptmpc: error: ADAPTMPC_CORE='garbage': this install has the core variants")
    assert out.stdout == ""


def test_the_traceback_on_request_and_for_other_importers():
    shown = run([sys.executable, "-m", "adaptmpc", "methods"], ADAPTMPC_CORE="garbage", ADAPTMPC_TRACEBACK="1")
    assert shown.returncode == 1 and "Traceback" in shown.stderr
    assert "CoreVariantError: ADAPTMPC_CORE='garbage'" in shown.stderr
    # A program that imports the package (not the command) gets the ImportError.
    other = run([sys.executable, "-c", "import adaptmpc"], ADAPTMPC_CORE="garbage")
    assert other.returncode == 1 and "CoreVariantError: ADAPTMPC_CORE='garbage'" in other.stderr
    script = run([sys.executable, "-c", "import sys; sys.argv[0] = 'mytool'; import adaptmpc"], ADAPTMPC_CORE="garbage")
    assert script.returncode == 1 and "Traceback" in script.stderr


def test_the_command_runs_with_a_built_variant():
    variant = _core.build_info()["variant"]
    out = run([sys.executable, "-m", "adaptmpc", "methods"], ADAPTMPC_CORE=str(variant))
    assert out.returncode == 0, out.stderr


# --------------------------------------------------------------- the needs


TABLE = ROOT / "cpp" / "bindings" / "x86_features.hpp"


SCRIPT_CMAKE = ROOT / "cmake" / "variant_features.cmake"


X86 = os.uname().machine in ("x86_64", "AMD64", "amd64")


# An instruction-set macro: __NAME__ defined as 1 (and GCC's and Clang's for CMPXCHG16B).
ISA_MACRO = re.compile(r"^#define (__[A-Z0-9][A-Z0-9_]*__|__GCC_HAVE_SYNC_COMPARE_AND_SWAP_16) 1$", re.M)


def table() -> dict[str, str]:
    """x86_features.hpp: {macro: name}."""
    rows = re.findall(r'^ADAPTMPC_X86_FEATURE\("([^"]+)", *"([^"]+)"', TABLE.read_text(), re.M)
    return {macro: name for name, macro in rows}


def the_build_compiler() -> str | None:
    """A compiler on PATH of the kind and version that built the loaded core
    (build_info's), or None."""
    built = str(_core.build_info()["compiler"])
    kind, _, version = built.partition(" ")
    for cxx in (("clang++", "c++") if kind == "clang" else ("g++", "c++")):
        path = shutil.which(cxx)
        if path is None:
            continue
        out = subprocess.run([path, "-dumpfullversion" if kind == "gcc" else "-dumpversion"], capture_output=True,
                             text=True, check=False)
        if out.returncode == 0 and version.startswith(out.stdout.strip()):
            return path
    return None


def cmake() -> str | None:
    return shutil.which("cmake", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")


def macros(cxx: str, *flags: str) -> set[str]:
    out = subprocess.run([cxx, *flags, "-dM", "-E", "-x", "c++", "-"], input="", capture_output=True, text=True,
                         check=True)
    return set(ISA_MACRO.findall(out.stdout))


def script_features(cxx: str, flags: str) -> list[str]:
    tool = cmake()
    assert tool is not None
    out = subprocess.run([tool, f"-DCOMPILER={cxx}", f"-DFLAGS={flags}", "-P", str(SCRIPT_CMAKE)],
                         capture_output=True, text=True, check=False, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Warning" not in out.stderr, out.stderr
    return [f for f in out.stdout.strip().split(",") if f]


needs_x86_compiler = pytest.mark.skipif(not X86 or cmake() is None or shutil.which("c++") is None,
                                        reason="needs x86-64, cmake and a C++ compiler")


V3_SET = {"avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave"}  # x86-64-v3 beyond v2


V2_SET = {"cx16", "sahf", "popcnt", "sse3", "sse4.1", "sse4.2", "ssse3"}


V4_SET = {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}


@needs_x86_compiler
def test_the_portable_variants_record_every_instruction_set_their_level_implies():
    cxx = shutil.which("c++")
    assert cxx is not None
    if subprocess.run([cxx, "-march=x86-64-v4", "-E", "-x", "c++", "-"], input="", capture_output=True,
                      check=False).returncode != 0:
        pytest.skip("the compiler does not know x86-64-v4")
    assert script_features(cxx, "-march=x86-64;-mtune=generic") == []
    v3 = set(script_features(cxx, "-march=x86-64-v3;-mtune=generic"))
    assert V2_SET | V3_SET <= v3, sorted(V2_SET | V3_SET - v3)
    assert not v3 & V4_SET
    v4 = set(script_features(cxx, "-march=x86-64-v4;-mtune=generic"))
    assert v3 | V4_SET <= v4, sorted(v3 | V4_SET - v4)


@pytest.mark.skipif(not X86, reason="x86-64 only")
def test_the_native_build_records_every_instruction_set_its_compiler_enabled():
    info = _core.build_info()
    if info["target_flags"] != "-march=native":
        pytest.skip("the loaded core is not a native build")
    cxx = the_build_compiler()
    if cxx is None:
        pytest.skip(f"no compiler here is the one that built the core ({info['compiler']})")
    enabled = macros(cxx, "-march=native") - macros(cxx, "-march=x86-64")
    known = table()
    assert enabled - set(known) == set(), "macros x86_features.hpp does not list"
    needs = set(_cpu.variants[str(info["variant"])])
    assert {known[m] for m in enabled} <= needs, sorted({known[m] for m in enabled} - needs)
    assert {"lzcnt", "bmi", "bmi2"} & {known[m] for m in enabled} <= needs  # (the probe's LZCNT)
    assert needs <= set(_cpu.features())  # and this CPU has them all


# /proc/cpuinfo's names of the table's instruction sets (the ones whose flag every
# kernel since long prints as CPUID reports them).
CPUINFO = {"sse3": "pni", "pclmul": "pclmulqdq", "ssse3": "ssse3", "fma": "fma", "cx16": "cx16", "sse4.1": "sse4_1",
           "sse4.2": "sse4_2", "movbe": "movbe", "popcnt": "popcnt", "aes": "aes", "xsave": "xsave", "avx": "avx",
           "f16c": "f16c", "rdrnd": "rdrand", "bmi": "bmi1", "avx2": "avx2", "bmi2": "bmi2", "avx512f": "avx512f",
           "avx512dq": "avx512dq", "rdseed": "rdseed", "adx": "adx", "avx512ifma": "avx512ifma",
           "clflushopt": "clflushopt", "clwb": "clwb", "avx512cd": "avx512cd", "sha": "sha_ni",
           "avx512bw": "avx512bw", "avx512vl": "avx512vl", "avx512vbmi": "avx512vbmi",
           "avx512vbmi2": "avx512_vbmi2", "gfni": "gfni", "vaes": "vaes", "vpclmulqdq": "vpclmulqdq",
           "avx512vnni": "avx512_vnni", "avx512bitalg": "avx512_bitalg", "avx512vpopcntdq": "avx512_vpopcntdq",
           "avx512vp2intersect": "avx512_vp2intersect", "avx512bf16": "avx512_bf16", "avx512fp16": "avx512_fp16",
           "avxvnni": "avx_vnni", "xsaveopt": "xsaveopt", "xsavec": "xsavec", "sahf": "lahf_lm", "lzcnt": "abm",
           "abm": "abm", "sse4a": "sse4a", "prfchw": "3dnowprefetch", "xop": "xop", "fma4": "fma4", "tbm": "tbm",
           "clzero": "clzero", "movdiri": "movdiri", "movdir64b": "movdir64b", "serialize": "serialize",
           "amx-tile": "amx_tile", "amx-int8": "amx_int8", "amx-bf16": "amx_bf16", "wbnoinvd": "wbnoinvd"}


OLD_FLAGS = {"sse3", "ssse3", "fma", "cx16", "sse4.1", "sse4.2", "movbe", "popcnt", "aes", "xsave", "avx", "f16c",
             "bmi", "avx2", "bmi2", "avx512f", "avx512dq", "avx512cd", "avx512bw", "avx512vl", "sahf", "lzcnt"}


@pytest.mark.skipif(not (X86 and Path("/proc/cpuinfo").exists()), reason="x86-64 Linux only")
def test_the_cpu_check_agrees_with_the_kernel():
    text = Path("/proc/cpuinfo").read_text()
    flags = set(re.search(r"^flags\s*:(.*)$", text, re.M).group(1).split())  # type: ignore[union-attr]
    have = set(_cpu.features())
    assert set(CPUINFO) <= set(table().values())
    # What the kernel reports, the check finds (a wrong CPUID bit would miss it) ...
    assert {n for n, f in CPUINFO.items() if f in flags} <= have
    # ... and, for the sets every kernel names, nothing it does not report.
    assert {n for n in OLD_FLAGS & have if CPUINFO[n] not in flags} == set()


def test_a_variant_whose_needs_the_cpu_lacks_is_never_chosen():
    v3 = sorted(V2_SET | V3_SET)
    no_lzcnt = [f for f in v3 if f != "lzcnt"]
    assert choose({"x86_64": [], "x86_64_v3": v3}, v3) == "x86_64_v3"
    assert choose({"x86_64": [], "x86_64_v3": v3}, no_lzcnt) == "x86_64"
    with pytest.raises(CoreVariantError, match="native needs lzcnt"):
        choose({"native": v3}, no_lzcnt)
