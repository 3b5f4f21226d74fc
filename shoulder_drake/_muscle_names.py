"""Muscle names as well as segment ids wherever a user names muscles (issue 16).

``"supraspinatus"`` stands for every segment of that muscle (SSP1, SSP2),
``"teres minor"`` / ``"teres_minor"`` for TMIN1, TMIN2, and ``"rotator_cuff"``
for the group; the names are the ``muscle`` and ``group`` columns of the
muscle table (``shoulder_drake/data/muscle_segments.csv``).  Matching is
case-insensitive and treats spaces, hyphens and underscores alike; an exact
segment id always wins.
"""

from __future__ import annotations

from typing import Iterable, Protocol

from ._checks import id_list
from .errors import InputError


class _Segment(Protocol):
    id: str
    muscle: str
    group: str


def _key(s: str) -> str:
    return s.strip().lower().replace("-", "_").replace(" ", "_")


def expand_muscle_names(name: str, value: object, segments: Iterable[_Segment]) -> tuple[str, ...]:
    """Segment ids for ``value``: ids, muscle names or group names (or a comma-separated string).

    Parameters
    ----------
    name : the argument's name, for messages
    value : str or iterable of str
    segments : the table's segments (``Anatomy.muscles``), in table order

    Returns
    -------
    tuple of str
        Segment ids in the order named (a muscle's segments in table order),
        each once.

    Raises
    ------
    InputError
        For a name that is neither an id, a muscle nor a group; the message
        lists the known ones.
    """
    segs = list(segments)
    ids = [s.id for s in segs]
    by_id = {_key(s.id): s.id for s in segs}
    by_muscle: dict[str, list[str]] = {}
    for s in segs:
        by_muscle.setdefault(_key(s.muscle), []).append(s.id)
    by_group: dict[str, list[str]] = {}
    for s in segs:
        by_group.setdefault(_key(s.group), []).append(s.id)
    out: list[str] = []
    for tok in id_list(name, value):
        if tok in ids:
            hit = [tok]
        else:
            k = _key(tok)
            hit = [by_id[k]] if k in by_id else by_muscle.get(k) or by_group.get(k)
        if not hit:
            raise InputError(f"{name}: unknown muscle id {tok!r} (not a segment id, muscle or group); known segment ids are {ids}, muscles "
                             f"{sorted(by_muscle)}, groups {sorted(by_group)}.")
        out += [h for h in hit if h not in out]
    return tuple(out)


__all__ = ["expand_muscle_names"]
