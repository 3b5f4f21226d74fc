"""The factors of a sweep: anatomy, poses, loads, methods and what-ifs; read from TOML and checked before any work.

A sweep is the full factorial product of its factors (:class:`Sweep`).
Every factor is a frozen, keyword-only dataclass in SI units and radians;
the TOML file, which people write, names its units in its keys
(``elevation_deg``, ``hand_load_N``, ``defect_depth_m``), like the CLI.

TOML layout (every table optional except ``[poses]``; unknown keys, empty
factors and more than ``max_cases`` cases are named errors)::

    name = "cuff tear study"        # free text
    max_cases = 100000               # refuse larger expansions (default MAX_CASES)
    body_mass_kg = 75.0              # for joint_reaction_bw
    [anatomy]                        # or [[anatomy]] tables, each with a name
    name = "default"                 # humerus_mesh, scapula_mesh, muscle_table, scapula_joint_center_m,
                                     # accept_poor_registration as on the CLI
    [poses]                          # a grid ...
    plane_deg = [0, 30, 60]          # a list, or {start = 0, stop = 60, step = 30} (stop included)
    elevation_deg = {start = 20, stop = 100, step = 10}
    axial_deg = [0]
    # list_deg = [[0, 30, 0], [45, 60, 10]]   ... or explicit (plane, elevation, axial) triples
    [loads]
    arm_weight = true                # 35 N at 0.3 m, 2:1 rhythm, added to every load case
    hand_load_N = [0, 10, 20, 40]    # weights held in the hand (0.6 m along the humerus)
    hand_directions = "gravity"      # or {sphere = 26}, or [[x, y, z], ...] unit vectors in the thorax frame
    torques_Nm = [[0, 0, 5]]         # pure torques in J, each its own load case
    named = ["+elevation"]           # the thesis's worked cases (shoulder_drake.forces.cases)
    [methods]
    names = ["asfe", "sum-stress2"]
    stability = ["ratio"]            # "ratio" (enforced, the elevation study's default) and/or "none"
    stability_margin = 0.95
    [[what_ifs]]
    name = "intact"
    [[what_ifs]]
    name = "ssp_tear"
    disable = ["SSP1", "SSP2"]       # or "SSP1,SSP2"
    # labrum = false, labrum_gap_deg = [60, 120], glenoid_version_deg = 10, glenoid_inclination_deg = 0,
    # defect_center_deg = 90, defect_half_width_deg = 30, defect_depth_m = 0.002

A hand load of 0 N is one load case whatever the directions (it has none).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .._cache import content_key
from .._checks import id_list
from ..anatomy.articular import ArticularParameters
from ..anatomy.frames import Pose
from ..errors import InputError
from ..forces.loads import HAND_DISTANCE_M

#: Most cases a sweep accepts unless its spec (``max_cases``) or the caller says otherwise.
MAX_CASES = 1_000_000
#: Most entries one factor axis may list (a 0.1 deg grid over 0..120 deg is 1201).
MAX_AXIS = 5000
#: Largest elevation a sweep accepts, deg (the wrapping's validated range, as the elevation study).
MAX_ELEVATION_DEG = 120.0
#: Largest hand load, N (a typo such as 1e9 is refused).
MAX_HAND_LOAD_N = 5000.0
#: Largest pure torque, N m.
MAX_TORQUE_NM = 500.0
LOAD_KINDS = ("arm_weight", "hand", "torque", "named")
STABILITY_CHOICES = ("ratio", "none")


@dataclass(frozen=True, kw_only=True)
class AnatomySpec:
    """How to load one anatomy (the packaged one by default); workers load it themselves from this recipe."""

    name: str = "default"
    humerus_mesh: str | None = None
    scapula_mesh: str | None = None
    muscle_table: str | None = None
    scapula_joint_center_m: tuple[float, float, float] | None = None
    accept_poor_registration: bool = False

    def load(self):
        """The :class:`~shoulder_drake.anatomy.Anatomy` (cached on disk by :func:`load_anatomy`)."""
        from ..anatomy import load_anatomy

        centre = None if self.scapula_joint_center_m is None else np.array(self.scapula_joint_center_m, float)
        custom = self.humerus_mesh or self.scapula_mesh or self.muscle_table or centre is not None
        return load_anatomy(self.humerus_mesh, self.scapula_mesh, self.muscle_table, scapula_joint_center=centre,
                            name=self.name if custom else None,
                            allow_poor_registration=self.accept_poor_registration)


@dataclass(frozen=True, kw_only=True)
class LoadCase:
    """One external load, a function of the pose (:meth:`load_at`).

    kind : ``arm_weight`` (nothing else), ``hand`` (``magnitude_N`` along the unit ``direction_T``, in the
        thorax frame, at the hand), ``torque`` (``torque_J_Nm`` in J) or ``named`` (thesis worked case ``name``)
    arm_weight : add the arm weight (35 N at 0.3 m, 2:1 rhythm)
    """

    kind: str = "arm_weight"
    arm_weight: bool = True
    magnitude_N: float = 0.0
    direction_T: tuple[float, float, float] = (0.0, 0.0, -1.0)
    torque_J_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ""

    @property
    def label(self) -> str:
        base = {"arm_weight": "no external load", "hand": f"hand {self.magnitude_N:g} N along T "
                f"({', '.join(f'{x:.3f}' for x in self.direction_T)})",
                "torque": f"torque ({', '.join(f'{x:g}' for x in self.torque_J_Nm)}) N m in J",
                "named": f"worked case {self.name}"}[self.kind]
        return (base + " + arm weight") if self.arm_weight else base

    def load_at(self, pose: Pose):
        """The :class:`~shoulder_drake.forces.Load` at ``pose``."""
        from ..forces import Load, arm_weight, thorax_load, torque
        from ..forces.cases import worked_case_load

        parts = [arm_weight(pose)] if self.arm_weight else []
        if self.kind == "hand" and self.magnitude_N > 0:
            parts.append(thorax_load(self.magnitude_N * np.array(self.direction_T), [0.0, 0.0, -HAND_DISTANCE_M],
                                     pose, label=f"hand load {self.magnitude_N:g} N"))
        elif self.kind == "torque":
            parts.append(torque(np.array(self.torque_J_Nm), label="torque"))
        elif self.kind == "named":
            parts.append(worked_case_load(self.name, pose))
        out = Load(label="no load")
        for p in parts:
            out = out + p
        return out


@dataclass(frozen=True, kw_only=True)
class WhatIf:
    """A named clinical what-if: segments that cannot act and the articular geometry."""

    name: str = "intact"
    disable: tuple[str, ...] = ()
    articular: ArticularParameters = field(default_factory=ArticularParameters)


@dataclass(frozen=True, kw_only=True)
class Case:
    """One case of a sweep (its ``case_id`` is its place in the factorial order, see :meth:`Sweep.cases`)."""

    case_id: int
    anatomy: AnatomySpec
    pose: Pose
    what_if: WhatIf
    load: LoadCase
    method: str
    stability: str


def sphere_directions(n: int = 26) -> np.ndarray:
    """(n, 3) unit vectors spread over the sphere, deterministic.

    26: the 3 x 3 x 3 cube's directions (6 faces, 12 edges, 8 corners),
    which contain the six axes; other n: a Fibonacci lattice.
    """
    n = int(n)
    if n < 1 or n > MAX_AXIS:
        raise InputError(f"sphere directions must number 1..{MAX_AXIS}, given {n}.")
    if n == 26:
        v = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)], float)
    else:
        k = np.arange(n) + 0.5
        z = 1.0 - 2.0 * k / n
        phi = math.pi * (3.0 - math.sqrt(5.0)) * k
        v = np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    return v / np.linalg.norm(v, axis=1)[:, None]


@dataclass(frozen=True, kw_only=True)
class Sweep:
    """A factorial study: every anatomy x pose x what-if x load x method x stability criterion.

    Build it with :meth:`from_toml` / :meth:`from_dict` (checked, named errors) or directly
    (SI units, radians in the poses); :meth:`run` runs it (module :mod:`.sweep_run`).
    ``max_cases`` bounds the expansion (checked before anything is expanded).
    """

    name: str = "sweep"
    anatomies: tuple[AnatomySpec, ...] = (AnatomySpec(),)
    poses: tuple[Pose, ...] = ()
    loads: tuple[LoadCase, ...] = (LoadCase(),)
    methods: tuple[str, ...] = ("asfe",)
    stabilities: tuple[str, ...] = ("ratio",)
    what_ifs: tuple[WhatIf, ...] = (WhatIf(),)
    stability_margin: float = 0.95
    body_mass_kg: float = 75.0
    max_cases: int = MAX_CASES

    def __post_init__(self) -> None:
        from ..forces import METHODS

        for f in ("anatomies", "poses", "loads", "methods", "stabilities", "what_ifs"):
            object.__setattr__(self, f, tuple(getattr(self, f)))
            if not getattr(self, f):
                raise InputError(f"Sweep.{f} is empty: every factor needs at least one entry.")
        for m in self.methods:
            if m not in METHODS:
                raise InputError(f"methods: {m!r} is not a force method; allowed {list(METHODS)}.")
        for s in self.stabilities:
            if s not in STABILITY_CHOICES:
                raise InputError(f"stability: {s!r} is not allowed; allowed {list(STABILITY_CHOICES)}.")
        for f, items in (("methods", self.methods), ("stabilities", self.stabilities),
                         ("what_ifs", [w.name for w in self.what_ifs]), ("anatomies", [a.name for a in self.anatomies]),
                         ("poses", self.poses), ("loads", self.loads)):
            seen: set = set()
            dup = sorted({str(x) for x in items if x in seen or seen.add(x)})
            if dup:
                raise InputError(f"{f} lists the same entry twice: {dup[:3]}.")
        if not 0.0 < float(self.stability_margin) <= 1.0:
            raise InputError(f"stability_margin must be in (0, 1], given {self.stability_margin!r}.")
        from .elevation import MASS_RANGE_KG

        if not MASS_RANGE_KG[0] <= float(self.body_mass_kg) <= MASS_RANGE_KG[1]:
            raise InputError(f"body_mass_kg must lie in {MASS_RANGE_KG[0]:g}..{MASS_RANGE_KG[1]:g} kg, "
                             f"given {self.body_mass_kg!r}.")
        if not isinstance(self.max_cases, int) or isinstance(self.max_cases, bool) or self.max_cases < 1:
            raise InputError(f"max_cases must be a positive integer, given {self.max_cases!r}.")
        if self.n_cases > self.max_cases:
            raise InputError(f"the sweep expands to {self.n_cases} cases, more than max_cases = {self.max_cases} "
                             f"({self.shape_text}); raise max_cases or use fewer factors.")

    @property
    def shape(self) -> dict[str, int]:
        return {"anatomies": len(self.anatomies), "poses": len(self.poses), "what_ifs": len(self.what_ifs),
                "loads": len(self.loads), "methods": len(self.methods), "stabilities": len(self.stabilities)}

    @property
    def shape_text(self) -> str:
        return " x ".join(f"{v} {k}" for k, v in self.shape.items())

    @property
    def n_cases(self) -> int:
        return math.prod(self.shape.values())

    def cases(self) -> Iterator[Case]:
        """Every case, in the fixed factorial order anatomy, pose, what-if, load, method, stability
        (``case_id`` counts up in this order; it does not depend on how the cases are grouped or run)."""
        prod = itertools.product(self.anatomies, self.poses, self.what_ifs, self.loads, self.methods,
                                 self.stabilities)
        for i, (a, p, w, ld, m, s) in enumerate(prod):
            yield Case(case_id=i, anatomy=a, pose=p, what_if=w, load=ld, method=m, stability=s)

    def to_dict(self) -> dict:
        """JSON-ready canonical form (SI, radians): what the run's manifest stores and :attr:`key` hashes."""
        return {"name": self.name, "anatomies": [asdict(a) for a in self.anatomies],
                "poses_rad": [[p.plane_of_elevation, p.elevation, p.axial_rotation] for p in self.poses],
                "loads": [asdict(ld) for ld in self.loads], "methods": list(self.methods),
                "stabilities": list(self.stabilities),
                "what_ifs": [{"name": w.name, "disable": list(w.disable), "articular": asdict(w.articular)}
                             for w in self.what_ifs],
                "stability_margin": float(self.stability_margin), "body_mass_kg": float(self.body_mass_kg)}

    @property
    def key(self) -> str:
        """Content key of everything that decides the results (not ``name`` or ``max_cases``)."""
        d = self.to_dict()
        d.pop("name")
        from .._version import __version__

        return content_key("sweep", __version__, d)

    def run(self, out, **kw):
        """Run (or resume) this sweep into the folder ``out``: :func:`~.sweep.run_sweep` (same keywords)."""
        from .sweep import run_sweep

        return run_sweep(self, out, **kw)

    @classmethod
    def from_toml(cls, path, *, max_cases: int | None = None) -> "Sweep":
        """Read and check a TOML spec (module docstring); ``max_cases`` overrides the file's."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"spec {str(path)!r} cannot be read: {getattr(exc, 'strerror', None) or exc}.") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"spec {str(path)!r} is not valid TOML: {exc}.") from None
        return cls.from_dict(data, max_cases=max_cases)

    @classmethod
    def from_dict(cls, data: dict, *, max_cases: int | None = None) -> "Sweep":
        """Check a parsed spec (the TOML layout of the module docstring) and build the sweep."""
        from .sweep_parse import parse_spec

        return parse_spec(cls, data, max_cases=max_cases)


def disabled_ids(value: Any, where: str) -> tuple[str, ...]:
    """Segment ids from a list or a comma-separated string (checked against the anatomy when it is loaded)."""
    try:
        return id_list(where, value)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def articular_fields() -> tuple[str, ...]:
    return tuple(f.name for f in fields(ArticularParameters))


__all__ = ["Sweep", "Case", "AnatomySpec", "LoadCase", "WhatIf", "sphere_directions", "MAX_CASES", "MAX_AXIS",
           "LOAD_KINDS", "STABILITY_CHOICES"]
