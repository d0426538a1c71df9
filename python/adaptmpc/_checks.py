"""The argument checks every layer shares: a real number, an integer, a
boolean, a seed, a float64 array, each refused with a TypeError or
ValueError that names the argument and says what was expected. (Arrays'
shapes and finiteness are the bindings' to check, in C++, before any work.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_FLOAT64 = np.dtype(np.float64)


def real(name: str, value: object, *, finite: bool = False) -> float:
    """``value`` as a float: a real number (int, float or a NumPy scalar, not
    a bool), and finite when ``finite``."""
    if type(value) is float:
        result = value
    elif isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    else:
        try:
            result = float(value)
        except OverflowError:  # an int of hundreds of digits
            raise ValueError(f"{name} must be a real number within the float range, got an integer of "
                             f"{len(str(abs(int(value))))} digits") from None
    if finite and not math.isfinite(result):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return result


def integer(name: str, value: object) -> int:
    """``value`` as an int: an integer (int or a NumPy integer, not a bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    return int(value)


def positive_int(name: str, value: object) -> int:
    """An integer >= 1."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer >= 1, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def boolean(name: str, value: object) -> bool:
    """A bool (or a NumPy bool): never a truthy string or number."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__}")
    return bool(value)


def seed(name: str, value: object) -> int | None:
    """None, or a non-negative integer seed."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be None or a non-negative integer, got {type(value).__name__}")
    if value < 0:
        raise ValueError(f"{name} must be None or a non-negative integer, got {value!r}")
    return int(value)


def float64(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as a float64 array (no copy when it already is one),
    refusing non-real dtypes (bool, complex, object, strings)."""
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        return value
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be a real floating-point array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def bounds(name: str, value: object, lo: float, hi: float) -> tuple[float, float]:
    """A pair (low, high) of finite reals with lo <= low <= high <= hi."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise TypeError(f"{name} must be a pair (low, high), got {value!r}")
    a, b = (real(name, v) for v in value)
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise ValueError(f"{name} must be (low, high) with {lo:g} <= low <= high <= {hi:g}, got {value!r}")
    return a, b


__all__ = ["FloatArray", "boolean", "bounds", "float64", "integer", "positive_int", "real", "seed"]
