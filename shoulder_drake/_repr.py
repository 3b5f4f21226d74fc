"""Short ``repr`` for result dataclasses: arrays by shape, long tuples by length."""

from __future__ import annotations

import dataclasses

import numpy as np


def _short(v: object) -> str:
    if isinstance(v, np.ndarray):
        if v.size <= 3 and v.ndim <= 1:
            return np.array2string(v, precision=4, separator=", ")
        return f"array(shape={v.shape}, dtype={v.dtype})"
    if isinstance(v, (tuple, list)) and len(v) > 4:
        inner = type(v[0]).__name__ if v else ""
        return f"<{len(v)} × {inner}>" if inner not in ("float", "int", "str") else f"<{len(v)} {inner}s>"
    if isinstance(v, float):
        return f"{v:.6g}"
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return f"{type(v).__name__}(…)"
    return repr(v)


def summary_repr(self: object) -> str:
    """``Name(field=value, ...)`` with arrays and long sequences summarised (not printed in full)."""
    parts = [f"{f.name}={_short(getattr(self, f.name))}" for f in dataclasses.fields(self) if f.repr]  # type: ignore[arg-type]
    return f"{type(self).__name__}({', '.join(parts)})"


__all__ = ["summary_repr"]
