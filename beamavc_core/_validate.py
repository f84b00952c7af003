"""One checker per kind of input; every public function validates through these.

Each raises a :class:`ParameterError` (``ValueError``) or :class:`ParameterTypeError`
(``TypeError``) whose message names the argument, the value and what is allowed.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .numbering import to_paper


class BeamAVCError(Exception):
    """Base class of every error beamavc_core raises on purpose."""


class ParameterError(BeamAVCError, ValueError):
    """A parameter has a value outside what is allowed."""


class ParameterTypeError(BeamAVCError, TypeError):
    """A parameter has the wrong type."""


class DesignError(BeamAVCError, ValueError):
    """A requested controller design cannot be made (the message says why)."""


def real(name: str, value, *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False) -> float:
    """A finite real number in [low, high] (open ends where asked)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterTypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    allowed = f"{lo}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{hi}"
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value} is not finite; allowed: {allowed}")
    if low is not None and (value < low or (low_open and value == low)):
        raise ParameterError(f"{name} = {value:g} is out of range; allowed: {allowed}")
    if high is not None and (value > high or (high_open and value == high)):
        raise ParameterError(f"{name} = {value:g} is out of range; allowed: {allowed}")
    return value


def positive(name: str, value, *, high: float | None = None) -> float:
    """A finite number > 0 (and <= high where given)."""
    return real(name, value, low=0.0, low_open=True, high=high)


def _int_text(value: int) -> str:
    """An integer for a message: digits, or 6 significant figures when huge."""
    return str(value) if abs(value) < 10 ** 15 else f"{float(value):.6g}"


def integer(name: str, value, low: int, high: int) -> int:
    """An integer in [low, high] (an int, not a float that happens to be whole)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterTypeError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    value = int(value)
    if not low <= value <= high:
        raise ParameterError(f"{name} = {_int_text(value)} is out of range; "
                             f"allowed: integers {_int_text(low)} to {_int_text(high)}")
    return value


def index(name: str, value, n: int, what: str = "element") -> int:
    """A 0-based index into n items; the message gives both numberings."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterTypeError(f"{name} must be an integer {what} index, got {value!r}")
    if not 0 <= int(value) < n:
        raise ParameterError(
            f"{name} = {_int_text(int(value))} (0-based; {what} {_int_text(to_paper(int(value)))}) is out of range; "
            f"allowed: 0 to {n - 1} ({what}s 1 to {n})")
    return int(value)


def flag(name: str, value) -> bool:
    """A bool (numpy's included); 'off', 0 or None are refused, not read as truth values."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterTypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def instance(name: str, value, cls, optional: bool = False):
    """An instance of cls (or None where optional)."""
    if (value is None and optional) or isinstance(value, cls):
        return value
    allowed = f"a {cls.__name__}" + (" or None" if optional else "")
    raise ParameterTypeError(f"{name} must be {allowed}, got {type(value).__name__}")


def modal(value):
    """A ModalResult (the `modes` argument of every analysis)."""
    from .modal import ModalResult
    return instance("modes", value, ModalResult)


def rayleigh(value):
    """A Rayleigh damping or None (undamped)."""
    from .damping import Rayleigh
    return instance("damping", value, Rayleigh, optional=True)


def choice(name: str, value, allowed: tuple[str, ...]) -> str:
    """One of a fixed set of strings."""
    if not isinstance(value, str) or value not in allowed:
        raise ParameterError(f"{name} = {value!r} is not allowed; choose one of {', '.join(allowed)}")
    return value


def finite_array(name: str, value) -> np.ndarray:
    """A float array with only finite entries."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} contains NaN or inf; all entries must be finite")
    return arr
