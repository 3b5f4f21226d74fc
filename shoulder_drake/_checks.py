"""Small argument validators shared by every stage.

They raise :class:`~shoulder_drake.errors.InputError` with a message that
names the argument, echoes the value received and says what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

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


def lock_arrays(obj: Any, _seen: set | None = None) -> Any:
    """Make every array reachable from ``obj`` read-only again and return ``obj``.

    Pickling drops the flag, so frozen results that come back from a worker
    process or the disk cache are walked: dataclass fields, tuples, lists and
    dict values.
    """
    seen = set() if _seen is None else _seen
    if id(obj) in seen:
        return obj
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        obj.setflags(write=False)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            lock_arrays(getattr(obj, f.name), seen)
    elif isinstance(obj, (tuple, list)):
        for v in obj:
            lock_arrays(v, seen)
    elif isinstance(obj, dict):
        for v in obj.values():
            lock_arrays(v, seen)
    return obj


def positive_int(name: str, value: object) -> int:
    """Return ``value`` as an int >= 1 (a bool or a non-integral number is refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)) and not hasattr(value, "__index__"):
        raise InputError(f"{name} must be a whole number >= 1, given {value!r}.")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a whole number >= 1, given {value!r}.") from None
    if not math.isfinite(x) or x != int(x) or x < 1:
        raise InputError(f"{name} must be a whole number >= 1, given {value!r}.")
    return int(x)


def id_list(name: str, value: object) -> tuple[str, ...]:
    """Segment (or other) ids from an iterable of strings or one comma-separated string.

    Blanks are dropped; duplicates are kept in order of first appearance
    only once.  Emptiness is the caller's to judge.
    """
    if value is None:
        return ()
    if isinstance(value, str):
        items = value.split(",")
    else:
        try:
            items = list(value)  # type: ignore[call-overload]
        except TypeError:
            raise InputError(f"{name} must be ids as a comma-separated string or a list of strings, "
                             f"given {value!r}.") from None
    out: list[str] = []
    for it in items:
        if not isinstance(it, str):
            raise InputError(f"{name} must hold strings (ids), given {it!r} in {value!r}.")
        s = it.strip()
        if s and s not in out:
            out.append(s)
    return tuple(out)


def _shape_str(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")
