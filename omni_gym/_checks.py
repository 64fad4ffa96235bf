"""Argument checks shared by the environments, the tasks and the mismatch settings.

Each raises ``ValueError`` naming the argument, for a wrong type (a string, a bool, None where a number
is expected) as for a bad value, so that a caller catching ``ValueError`` sees every bad argument.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from omni_gym.kernels import all_finite

__all__ = ["as_real_array", "checked_actions", "is_number", "check_number", "check_vector"]


def is_number(value: Any) -> bool:
    """A real number (Python or numpy int or float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    allow_inf: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name``.

    The value must be a real number, finite unless ``allow_inf`` (then only +inf passes, when ``high`` is
    None), and within [low, high] (``(low, high]`` with ``low_open``).
    """
    unit = f" {unit}" if unit else ""
    what = "a number" if allow_inf and high is None else "a finite number"
    if low is not None and high is not None:
        what += f" in {'(' if low_open else '['}{low:g}, {high:g}]{unit}"
    elif low is not None:
        what += f" {'>' if low_open else '≥'} {low:g}{unit}"
    elif high is not None:
        what += f" ≤ {high:g}{unit}"
    if allow_inf and high is None:
        what += " (inf allowed)"
    if not is_number(value):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # a Python int beyond the float range
        raise ValueError(f"{name} must be {what}, got an integer beyond the float range") from None
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0 and high is None)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def check_vector(name: str, value: Any, size: int, *, bound: float | None = None, unit: str = "") -> np.ndarray:
    """``value`` as a float array of ``size`` finite entries (each within ±``bound``), or ``ValueError``."""
    unit = f" {unit}" if unit else ""
    what = f"{size} finite numbers" + (f" within ±{bound:g}{unit}" if bound is not None else "")
    if isinstance(value, (str, bytes)) or not all(is_number(v) for v in np.ravel(np.asarray(value, dtype=object))):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if a.shape != (size,) or not np.isfinite(a).all() or (bound is not None and np.abs(a).max() > bound):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return a


def as_real_array(value: Any, noun: str, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` (an action, a batch of actions, a residual) as float64 of ``shape``, or ``ValueError``.

    Real numbers only: strings (even ``"0.5"``), complex values, None and records are refused, as are
    Python ints beyond the float64 range; non-finite entries pass (the caller names them).
    """
    expected = f"{noun} must be real numbers with shape {shape}"
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as err:  # ragged nesting, odd objects
        raise ValueError(f"{expected}: {err}") from None
    kind = raw.dtype.kind
    if kind == "O":  # Python objects: numbers only (not None, which numpy would make NaN, strings, complex)
        bad = [v for v in raw.ravel().tolist()
               if v is None or isinstance(v, (str, bytes)) or (isinstance(v, numbers.Complex) and not is_number(v))]
        if bad:
            raise ValueError(f"{expected}; got {bad[0]!r} ({type(bad[0]).__name__})")
    elif kind not in "biuf":  # strings, complex, dates, records
        raise ValueError(f"{expected}; got an array of dtype {raw.dtype}")
    try:
        if kind == "f" and raw.dtype.itemsize > 8:  # long doubles beyond the float64 range: inf, refused later
            with np.errstate(over="ignore"):
                a = raw.astype(np.float64)
        else:
            a = np.asarray(raw, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"{expected}; an entry is beyond the float64 range") from None
    except (TypeError, ValueError) as err:
        raise ValueError(f"{expected}: {err}") from None
    if a.shape != tuple(shape):
        raise ValueError(f"{noun} has shape {a.shape}; expected {tuple(shape)}")
    return a


_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def checked_actions(value: Any, noun: str, shape: tuple[int, ...]) -> np.ndarray:
    """An action (1-D ``shape``) or a batch of them (2-D) as a float64 copy, or ``ValueError`` naming the
    bad entries: :func:`as_real_array`, then every entry finite. A float array of the right shape, the
    usual input of a step, skips the conversion checks."""
    if isinstance(value, np.ndarray) and value.shape == tuple(shape) and value.dtype in _FLOATS:
        a = value.astype(np.float64)
    else:
        a = as_real_array(value, noun, shape)
    if not all_finite(a):
        if a.ndim == 1:
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"{noun} has non-finite entries at indices {bad}: {a[bad].tolist()}")
        raise ValueError(f"{noun} have non-finite entries at (env, index) {np.argwhere(~np.isfinite(a)).tolist()}")
    return a
