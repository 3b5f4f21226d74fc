"""Checking a parsed sweep spec (the TOML layout of :mod:`.sweep_spec`) and turning it into a :class:`Sweep`.

Every error is an :class:`~shoulder_drake.errors.InputError` on one line
that names the key (``loads.hand_load_N``), the value received and what is
allowed.  Nothing is computed and no anatomy is loaded here, so a bad spec
fails in milliseconds, before any work.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..anatomy import frames
from ..anatomy.articular import ArticularParameters
from ..errors import InputError
from .sweep_spec import (
    MAX_AXIS, MAX_CASES, MAX_ELEVATION_DEG, MAX_HAND_LOAD_N, MAX_TORQUE_NM, AnatomySpec, LoadCase, WhatIf,
    disabled_ids, sphere_directions,
)

TOP_KEYS = ("name", "max_cases", "body_mass_kg", "anatomy", "poses", "loads", "methods", "what_ifs")
ANATOMY_KEYS = ("name", "humerus_mesh", "scapula_mesh", "muscle_table", "scapula_joint_center_m",
                "accept_poor_registration")
POSE_KEYS = ("plane_deg", "elevation_deg", "axial_deg", "list_deg")
LOAD_KEYS = ("arm_weight", "hand_load_N", "hand_directions", "torques_Nm", "named")
METHOD_KEYS = ("names", "stability", "stability_margin")
WHAT_IF_KEYS = ("name", "disable", "labrum", "labrum_gap_deg", "glenoid_version_deg", "glenoid_inclination_deg",
                "defect_center_deg", "defect_half_width_deg", "defect_depth_m")
#: Largest glenoid version / inclination of a what-if, deg (the articular model's limit).
MAX_TURN_DEG = 45.0


def _keys(where: str, d: Any, allowed: tuple[str, ...]) -> dict:
    if not isinstance(d, dict):
        raise InputError(f"{where} must be a table, given {type(d).__name__} {d!r}.")
    unknown = [k for k in d if k not in allowed]
    if unknown:
        raise InputError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {unknown}; allowed {list(allowed)}.")
    return d


def _number(where: str, v: Any, lo: float = -math.inf, hi: float = math.inf, unit: str = "") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        rng = f" within {lo:g}..{hi:g}{unit}" if math.isfinite(lo) or math.isfinite(hi) else ""
        raise InputError(f"{where} must be a finite number{rng}, given {v!r}.")
    return float(v)


def _bool(where: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise InputError(f"{where} must be true or false, given {v!r}.")
    return v


def _list(where: str, v: Any) -> list:
    if not isinstance(v, list):
        raise InputError(f"{where} must be a list, given {type(v).__name__} {v!r}.")
    if not v:
        raise InputError(f"{where} is empty: a factor needs at least one entry.")
    if len(v) > MAX_AXIS:
        raise InputError(f"{where} lists {len(v)} entries; at most {MAX_AXIS}.")
    return v


def _axis(where: str, v: Any, lo: float, hi: float) -> list[float]:
    """A list of numbers, or ``{start, stop, step}`` with stop included (deg)."""
    if isinstance(v, dict):
        _keys(where, v, ("start", "stop", "step"))
        missing = [k for k in ("start", "stop", "step") if k not in v]
        if missing:
            raise InputError(f"{where}: a range needs start, stop and step; missing {missing}.")
        a, b, s = (_number(f"{where}.{k}", v[k]) for k in ("start", "stop", "step"))
        if s <= 0 or b < a:
            raise InputError(f"{where}: a range needs step > 0 and stop >= start, given {v!r}.")
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        if n > MAX_AXIS:
            raise InputError(f"{where}: the range holds {n} values; at most {MAX_AXIS}.")
        out = [round(a + i * s, 9) for i in range(n)]
    else:
        out = [_number(f"{where}[{i}]", x) for i, x in enumerate(_list(where, v))]
    for x in out:
        _number(where, x, lo, hi, " deg")
    return out


def _pose(where: str, plane: float, elev: float, axial: float) -> frames.Pose:
    try:
        return frames.Pose.from_degrees(plane, elev, axial)
    except InputError as exc:
        raise InputError(f"{where}: pose (plane {plane:g}, elevation {elev:g}, axial {axial:g}) deg is not "
                         f"supported: {exc}") from None


def _poses(d: Any, budget: int, others: int, limit: int) -> tuple[frames.Pose, ...]:
    d = _keys("poses", d, POSE_KEYS)
    pr, er, ar = (tuple(math.degrees(x) for x in r) for r in (frames.PLANE_RANGE, frames.ELEVATION_RANGE,
                                                              frames.AXIAL_RANGE))
    er = (er[0], min(er[1], MAX_ELEVATION_DEG))
    if "list_deg" in d:
        grid = [k for k in ("plane_deg", "elevation_deg", "axial_deg") if k in d]
        if grid:
            raise InputError(f"poses: list_deg cannot be combined with the grid keys {grid}.")
        out = []
        for i, t in enumerate(_list("poses.list_deg", d["list_deg"])):
            if not isinstance(t, list) or len(t) != 3:
                raise InputError(f"poses.list_deg[{i}] must be [plane, elevation, axial] in deg, given {t!r}.")
            p, e, a = (_number(f"poses.list_deg[{i}]", x) for x in t)
            for v, (lo, hi) in ((p, pr), (e, er), (a, ar)):
                _number(f"poses.list_deg[{i}]", v, lo, hi, " deg")
            out.append(_pose(f"poses.list_deg[{i}]", p, e, a))
        return tuple(out)
    if "elevation_deg" not in d:
        raise InputError("poses: give elevation_deg (with optional plane_deg, axial_deg) or list_deg.")
    planes = _axis("poses.plane_deg", d.get("plane_deg", [0.0]), *pr)
    elevs = _axis("poses.elevation_deg", d["elevation_deg"], *er)
    axials = _axis("poses.axial_deg", d.get("axial_deg", [0.0]), *ar)
    n = len(planes) * len(elevs) * len(axials)
    if n > budget:  # counted before a single pose is built
        raise InputError(f"the sweep expands to {n * others} cases ({n} poses x {others} cases per pose), more "
                         f"than max_cases = {limit}; raise max_cases or use fewer factors.")
    return tuple(_pose("poses", p, e, a) for p in planes for e in elevs for a in axials)


def _vector(where: str, v: Any, hi: float, unit: str) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise InputError(f"{where} must be [x, y, z]{unit}, given {v!r}.")
    return tuple(_number(where, x, -hi, hi, unit) for x in v)  # type: ignore[return-value]


def _directions(v: Any) -> np.ndarray:
    where = "loads.hand_directions"
    if v == "gravity":
        return np.array([[0.0, 0.0, -1.0]])
    if isinstance(v, dict):
        _keys(where, v, ("sphere",))
        n = v.get("sphere")
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_AXIS:
            raise InputError(f"{where}.sphere must be a number of directions in 1..{MAX_AXIS}, given {n!r}.")
        return sphere_directions(n)
    if isinstance(v, list):
        out = []
        for i, x in enumerate(_list(where, v)):
            u = np.array(_vector(f"{where}[{i}]", x, math.inf, ""))
            if np.linalg.norm(u) < 1e-9:
                raise InputError(f"{where}[{i}] must be a non-zero direction, given {x!r}.")
            out.append(u / np.linalg.norm(u))
        return np.array(out)
    raise InputError(f"{where} must be \"gravity\", {{sphere = N}} or a list of [x, y, z], given {v!r}.")


def _loads(d: Any) -> tuple[LoadCase, ...]:
    from ..forces.cases import THESIS_CASES

    d = _keys("loads", d, LOAD_KEYS)
    arm = _bool("loads.arm_weight", d.get("arm_weight", True))
    out: list[LoadCase] = []
    if "hand_directions" in d and "hand_load_N" not in d:
        raise InputError("loads.hand_directions needs loads.hand_load_N (the magnitudes).")
    if "hand_load_N" in d:
        mags = [_number(f"loads.hand_load_N[{i}]", x, 0.0, MAX_HAND_LOAD_N, " N")
                for i, x in enumerate(_list("loads.hand_load_N", d["hand_load_N"]))]
        dirs = _directions(d.get("hand_directions", "gravity"))
        if len(mags) * len(dirs) > MAX_CASES:
            raise InputError(f"loads: {len(mags)} hand loads x {len(dirs)} directions exceed {MAX_CASES} load cases.")
        for m in mags:
            if m == 0.0:  # no hand load has no direction: one case
                out.append(LoadCase(kind="hand", arm_weight=arm, magnitude_N=0.0))
                continue
            out += [LoadCase(kind="hand", arm_weight=arm, magnitude_N=m, direction_T=tuple(float(x) for x in u))
                    for u in dirs]
    for i, t in enumerate(_list("loads.torques_Nm", d["torques_Nm"]) if "torques_Nm" in d else []):
        out.append(LoadCase(kind="torque", arm_weight=arm,
                            torque_J_Nm=_vector(f"loads.torques_Nm[{i}]", t, MAX_TORQUE_NM, " N m")))
    for i, name in enumerate(_list("loads.named", d["named"]) if "named" in d else []):
        if name not in THESIS_CASES:
            raise InputError(f"loads.named[{i}]: {name!r} is not a worked case; allowed {list(THESIS_CASES)}.")
        out.append(LoadCase(kind="named", arm_weight=arm, name=name))
    if not out:
        if not arm:
            raise InputError("loads: no load case (arm_weight = false and no hand loads, torques or named cases).")
        out.append(LoadCase(kind="arm_weight", arm_weight=True))
    return tuple(out)


def _what_if(i: int, d: Any) -> WhatIf:
    where = f"what_ifs[{i}]"
    d = _keys(where, d, WHAT_IF_KEYS)
    if "name" not in d or not isinstance(d["name"], str) or not d["name"].strip():
        raise InputError(f"{where}.name must be a non-empty name, given {d.get('name')!r}.")
    kw: dict[str, Any] = {}
    if "labrum" in d:
        kw["labrum"] = _bool(f"{where}.labrum", d["labrum"])
    if "labrum_gap_deg" in d:
        g = d["labrum_gap_deg"]
        if not isinstance(g, list) or len(g) != 2:
            raise InputError(f"{where}.labrum_gap_deg must be [from, to] in deg, given {g!r}.")
        kw["labrum_gap_deg"] = tuple(_number(f"{where}.labrum_gap_deg", x, -360, 360, " deg") for x in g)
    for key, target in (("glenoid_version_deg", "version_rad"), ("glenoid_inclination_deg", "inclination_rad")):
        if key in d:
            kw[target] = math.radians(_number(f"{where}.{key}", d[key], -MAX_TURN_DEG, MAX_TURN_DEG, " deg"))
    if "defect_center_deg" in d:
        kw["defect_center_deg"] = _number(f"{where}.defect_center_deg", d["defect_center_deg"], -360, 360, " deg")
    if "defect_half_width_deg" in d:
        kw["defect_half_width_deg"] = _number(f"{where}.defect_half_width_deg", d["defect_half_width_deg"], 0, 180,
                                              " deg")
    if "defect_depth_m" in d:
        kw["defect_depth_m"] = _number(f"{where}.defect_depth_m", d["defect_depth_m"], 0.0, 0.01, " m")
    try:
        params = ArticularParameters(**kw)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    return WhatIf(name=d["name"].strip(), disable=disabled_ids(d.get("disable", ()), f"{where}.disable"),
                  articular=params)


def _anatomies(v: Any) -> tuple[AnatomySpec, ...]:
    items = v if isinstance(v, list) else [v]
    out = []
    for i, d in enumerate(_list("anatomy", items)):
        where = "anatomy" if not isinstance(v, list) else f"anatomy[{i}]"
        d = _keys(where, d, ANATOMY_KEYS)
        kw: dict[str, Any] = {}
        for k in ("name", "humerus_mesh", "scapula_mesh", "muscle_table"):
            if k in d:
                if not isinstance(d[k], str) or not d[k].strip():
                    raise InputError(f"{where}.{k} must be a non-empty string, given {d[k]!r}.")
                kw[k] = d[k]
        if "scapula_joint_center_m" in d:
            kw["scapula_joint_center_m"] = _vector(f"{where}.scapula_joint_center_m", d["scapula_joint_center_m"],
                                                   1.0, " m")
        if "accept_poor_registration" in d:
            kw["accept_poor_registration"] = _bool(f"{where}.accept_poor_registration", d["accept_poor_registration"])
        out.append(AnatomySpec(**kw))
    return tuple(out)


def parse_spec(cls, data: dict, *, max_cases: int | None = None):
    """The :class:`~.sweep_spec.Sweep` of a parsed spec (``cls``); every check of the module docstring."""
    from ..forces import METHODS

    d = _keys("spec", data, TOP_KEYS)
    if "poses" not in d:
        raise InputError("spec: the [poses] table is missing (a sweep needs at least one pose).")
    limit = d.get("max_cases", MAX_CASES) if max_cases is None else max_cases
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise InputError(f"max_cases must be a positive integer, given {limit!r}.")
    methods = _keys("methods", d.get("methods", {}), ("names", "stability", "stability_margin"))
    names = [str(m) for m in _list("methods.names", methods.get("names", ["asfe"]))]
    for m in names:
        if m not in METHODS:
            raise InputError(f"methods.names: {m!r} is not a force method; allowed {list(METHODS)}.")
    stab = [str(s) for s in _list("methods.stability", methods.get("stability", ["ratio"]))]
    margin = _number("methods.stability_margin", methods.get("stability_margin", 0.95), 1e-9, 1.0)
    what_ifs = tuple(_what_if(i, w) for i, w in enumerate(_list("what_ifs", d.get("what_ifs", [{"name": "intact"}]))))
    name = d.get("name", "sweep")
    if not isinstance(name, str):
        raise InputError(f"name must be a string, given {name!r}.")
    from .elevation import MASS_RANGE_KG

    anatomies, loads = _anatomies(d.get("anatomy", {})), _loads(d.get("loads", {}))
    others = len(anatomies) * len(loads) * len(names) * len(stab) * len(what_ifs)
    poses = _poses(d["poses"], max(0, limit // others), others, limit)
    kw = dict(name=name, anatomies=anatomies, poses=poses, loads=loads, methods=tuple(names),
              stabilities=tuple(stab), what_ifs=what_ifs,
              stability_margin=margin,
              body_mass_kg=_number("body_mass_kg", d.get("body_mass_kg", 75.0), *MASS_RANGE_KG, " kg"),
              max_cases=limit)
    return cls(**kw)


__all__ = ["parse_spec", "TOP_KEYS", "POSE_KEYS", "LOAD_KEYS", "METHOD_KEYS", "WHAT_IF_KEYS", "ANATOMY_KEYS"]
