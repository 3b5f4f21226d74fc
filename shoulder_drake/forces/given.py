"""Muscle forces given by the user (``--forces-json``), checked strictly.

Accepted files: a JSON object ``{segment id: force in N}``, or the output
of ``shoulder-drake forces --json`` (its ``forces_N`` object).  Every value
must be a finite number >= 0; ids must be known.  Nothing is clipped or
dropped silently: anything else is an :class:`~shoulder_drake.errors.InputError`
naming the file, the key and the value.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError
from .problem import ForceProblem
from .results import ForceSolution, make_solution


#: Largest force a user may give one segment, N: a thousand times any muscle's Fmax, so a typo
#: (1e200) is refused instead of overflowing the joint reaction.
MAX_GIVEN_FORCE_N = 1e6


def _refuse_constant(token: str) -> float:
    raise ValueError(f"{token} is not a JSON number")


def parse_forces(data: object, ids: tuple[str, ...], where: str = "forces") -> dict[str, float]:
    """Validate a decoded forces object against segment ``ids`` -> {id: N} (missing ids are 0 N).

    Parameters
    ----------
    data : the decoded JSON: {id: N} or {"forces_N": {id: N}, ...}
    ids : the problem's segment ids
    where : how to name the source in messages
    """
    if isinstance(data, dict) and "forces_N" in data:
        data = data["forces_N"]
        where = f"{where} (forces_N)"
    if not isinstance(data, dict):
        raise InputError(f"{where} must be a JSON object {{segment id: force N}}, given {type(data).__name__} "
                         f"{data!r:.60}.")
    out: dict[str, float] = {}
    for k, v in data.items():
        if k not in ids:
            raise InputError(f"{where} names unknown muscle id {k!r}; known ids are {list(ids)}.")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise InputError(f"{where}[{k!r}] must be a finite number of newtons, given {v!r}.")
        if v < 0:
            raise InputError(f"{where}[{k!r}] must be >= 0 N (muscles only pull), given {v!r}.")
        if v > MAX_GIVEN_FORCE_N:
            raise InputError(f"{where}[{k!r}] must be at most {MAX_GIVEN_FORCE_N:g} N, given {v!r}.")
        out[k] = float(v)
    return out


def read_forces_json(path: str | Path, ids: tuple[str, ...]) -> dict[str, float]:
    """Read and validate a forces file (module docstring) -> {id: N}."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        data = json.loads(text, parse_constant=_refuse_constant)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"forces_json {str(path)!r} is not a readable JSON file: {exc}") from None
    return parse_forces(data, ids, where=f"forces_json {str(path)!r}")


def given_solution(problem: ForceProblem, forces: Mapping[str, float]) -> ForceSolution:
    """A :class:`ForceSolution` (method and status ``given``) for user-given forces on ``problem``.

    Disabled segments of the problem must not be given a force.
    """
    forces = parse_forces(dict(forces), problem.ids)
    off = [k for k, v in forces.items() if v > 0 and not problem.enabled[problem.ids.index(k)]]
    if off:
        raise InputError(f"forces are given for disabled segments {off}; a disabled segment carries no force.")
    F = np.array([forces.get(i, 0.0) for i in problem.ids])
    return make_solution(problem, "given", "given", F, None, 0.0)


__all__ = ["parse_forces", "read_forces_json", "given_solution", "MAX_GIVEN_FORCE_N"]
