"""Small argument validators shared by every stage.

They raise :class:`~shoulder_drake.errors.InputError` with a message that
names the argument, echoes the value received and says what is allowed.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from .errors import InputError


def finite_scalar(name: str, value: object) -> float:
    """Return ``value`` as a finite float or raise naming ``name``."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a finite number, given {value!r}.") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be a finite number, given {value!r}.")
    return x


def in_range(name: str, value: object, lo: float, hi: float, unit: str = "") -> float:
    """Return ``value`` as a float in the closed range [lo, hi]."""
    x = finite_scalar(name, value)
    if not lo <= x <= hi:
        raise InputError(
            f"{name} must lie in [{lo:g}, {hi:g}]{unit}, given {x:g}{unit}."
        )
    return x


def positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0."""
    x = finite_scalar(name, value)
    if x <= 0.0:
        raise InputError(f"{name} must be positive, given {x:g}.")
    return x


def finite_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a float array of the given shape (None = any size).

    Raises if the shape differs or any entry is not finite.
    """
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a numeric array of shape {shape}, given {value!r}.") from None
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        raise InputError(f"{name} must have shape {_shape_str(shape)}, given shape {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must contain only finite numbers, given {a.tolist()!r}.")
    return a


def readonly(a, dtype=float) -> np.ndarray:
    """A copy of ``a`` (as ``dtype``) that cannot be written (arrays inside frozen results)."""
    a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


def choice(name: str, value: object, allowed: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``allowed`` (strings)."""
    allowed = list(allowed)
    if value not in allowed:
        raise InputError(f"{name} must be one of {allowed}, given {value!r}.")
    return str(value)


def _shape_str(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")
