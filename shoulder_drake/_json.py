"""Strict JSON for every file and ``--json`` output: non-finite numbers become null.

A NaN or an infinity is never written as ``NaN``/``Infinity`` (not JSON);
the result that carried it says why in a status field.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON types (recursively): arrays as lists, numpy scalars as Python
    numbers, tuples as lists, non-finite floats as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def dumps(obj: Any, indent: int | None = 1, **kw) -> str:
    """Strict JSON text of ``obj`` (see :func:`jsonable`)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False, **kw)


__all__ = ["jsonable", "dumps"]
