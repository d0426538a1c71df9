"""Which compiled variant of the core a process loads.

A build compiles the C++ core once per variant (``CMakeLists.txt``): a
``pip install .`` one, ``native``, for the build machine's CPU; a portable
build (``ADAPTMPC_NATIVE=OFF``, what a wheel for other machines ships) on
x86-64 three, ``x86_64`` (SSE2, every x86-64 CPU), ``x86_64_v3`` (AVX2 and
FMA) and ``x86_64_v4`` (AVX-512), and elsewhere one, ``generic``. The small
``adaptmpc._cpu`` extension, compiled for the architecture's baseline, says
which instruction sets each variant needs and which the CPU has, so the best
runnable variant is chosen before any is loaded: a variant whose
instructions the CPU lacks would end the process, not raise.

The environment variable ``ADAPTMPC_CORE`` names a variant to load instead
(to compare them on one machine: ``ADAPTMPC_CORE=x86_64 python
bench/bench_core.py``); one this install lacks, or that the CPU cannot run,
is refused with the reason. Under the ``adaptmpc`` command (its script or
``python -m adaptmpc``) a refusal is one line and exit status 2, as the
command's other errors are (``ADAPTMPC_TRACEBACK=1`` shows where); any other
import raises :class:`CoreVariantError`.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType
from typing import Collection, Mapping, Sequence

ENV = "ADAPTMPC_CORE"

# Best first. A native build holds its one variant only.
PREFERENCE = ("native", "x86_64_v4", "x86_64_v3", "x86_64_v2", "x86_64", "generic")


class CoreVariantError(ImportError):
    """No built variant of the core can be loaded on this CPU (or the one
    ``ADAPTMPC_CORE`` names cannot)."""


def missing_features(needs: Sequence[str], features: Collection[str]) -> list[str]:
    """The instruction sets of ``needs`` that the CPU lacks, sorted."""
    return sorted(set(needs) - set(features))


def choose(built: Mapping[str, Sequence[str]], features: Collection[str], forced: str | None = None) -> str:
    """The variant to load, from ``built`` ({variant: the instruction sets it
    needs}) and the CPU's ``features``: ``forced`` if given, else the first
    of :data:`PREFERENCE` (then any other, by name) that the CPU can run.
    :class:`CoreVariantError` says why when there is none."""
    if not built:
        raise CoreVariantError("this install of adaptmpc has no compiled core; reinstall it (pip install .)")
    if forced is not None:
        if forced not in built:
            raise CoreVariantError(f"{ENV}={forced!r}: this install has the core variants {sorted(built)}")
        lacking = missing_features(built[forced], features)
        if lacking:
            raise CoreVariantError(f"{ENV}={forced!r}: this CPU lacks {', '.join(lacking)}, which that variant needs")
        return forced
    order = [v for v in PREFERENCE if v in built] + sorted(v for v in built if v not in PREFERENCE)
    for variant in order:
        if not missing_features(built[variant], features):
            return variant
    needs = "; ".join(f"{v} needs {', '.join(missing_features(built[v], features))}" for v in order)
    raise CoreVariantError(
        f"no variant of adaptmpc's core in this install runs on this CPU ({needs}): it was built for another "
        f"machine. Build it here (pip install .) or install a portable build (ADAPTMPC_NATIVE=OFF; see "
        f"docs/installation.md)")


def running_the_command() -> bool:
    """Whether this process is the ``adaptmpc`` command: its script (the
    console script ``adaptmpc``, ``adaptmpc.exe``) or ``python -m adaptmpc``
    (while the package is imported for it, ``sys.argv[0]`` is ``-m`` and the
    module is named in ``sys.orig_argv``)."""
    argv0 = sys.argv[0] if sys.argv else ""
    if argv0 == "-m":
        args = list(getattr(sys, "orig_argv", []))[1:]
        for i, arg in enumerate(args):
            if arg.startswith("-m"):
                module = arg[2:] or (args[i + 1] if i + 1 < len(args) else "")
                return module in ("adaptmpc", "adaptmpc.__main__")
        return False
    return os.path.basename(argv0) in ("adaptmpc", "adaptmpc.exe")


def load() -> ModuleType:
    """Imports and returns the chosen variant's extension module. Under the
    ``adaptmpc`` command, a :class:`CoreVariantError` ends the process with
    one line and status 2 instead (:func:`running_the_command`)."""
    from adaptmpc import _cpu

    forced = os.environ.get(ENV) or None
    try:
        variant = choose(dict(_cpu.variants), _cpu.features(), forced)
    except CoreVariantError as err:
        if running_the_command() and not os.environ.get("ADAPTMPC_TRACEBACK"):
            text = str(err).replace("\n", "\\n")
            sys.stderr.write(f"adaptmpc: error: {text} (ADAPTMPC_TRACEBACK=1 shows where)\n")
            sys.stderr.flush()
            raise SystemExit(2) from None
        raise
    return importlib.import_module(f"adaptmpc._core_{variant}")


__all__ = ["ENV", "PREFERENCE", "CoreVariantError", "choose", "load", "missing_features", "running_the_command"]
