"""The muscle table: 27 segments with PCSA, attachments and initial directions.

The default table is the thesis's Tables 3 and 4 (``data/muscle_segments.csv``,
source in ``data/README.md``).  Attachment coordinates in the table are in
frame J at rest, normalised by humerus length; :func:`read_muscle_table`
returns them as read and the anatomy loader scales them to metres.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError

#: Specific tension used by the thesis (Fmax = k * PCSA), N/m^2 (0.8 N/mm^2).
SPECIFIC_TENSION_PA = 0.8e6

#: Columns a muscle table must have (the schema of the default CSV).
REQUIRED_COLUMNS = (
    "id", "name", "muscle", "group", "pcsa_mm2", "insertion_body", "origin_body",
    "ins_x", "ins_y", "ins_z", "org_x", "org_y", "org_z",
    "init_dir_x", "init_dir_y", "init_dir_z",
)

#: Bodies an attachment may lie on.  Forearm insertions (TRI, BICL, BICS) are
#: rigidly attached to the humerus (elbow fixed), as in the thesis.
BODIES = ("humerus", "forearm", "scapula", "clavicle", "thorax")
GROUPS = ("rotator_cuff", "deltoid", "other")


@dataclass(frozen=True)
class MuscleRow:
    """One row of a muscle table as read (normalised coordinates)."""

    id: str
    name: str
    muscle: str
    group: str
    pcsa_mm2: float
    insertion_body: str
    origin_body: str
    insertion: np.ndarray  # (3,) normalised by humerus length, J at rest
    origin: np.ndarray  # (3,)
    initial_direction: np.ndarray  # (3,) unit
    table4_label: str = ""


@dataclass(frozen=True)
class MuscleSegment:
    """A muscle segment of the model, in SI units.

    Attributes
    ----------
    id, name, muscle, group : str
        ``group`` is ``rotator_cuff``, ``deltoid`` or ``other``.
    pcsa_m2 : float, m^2
    fmax_N : float, N; ``SPECIFIC_TENSION_PA * pcsa_m2``.
    insertion_body, origin_body : str
        One of :data:`BODIES`.
    p_H_insertion : (3,) float, m
        Insertion in the humerus frame H (= J at rest), snapped onto the
        humerus surface when it lies on the humerus.
    p_J_origin : (3,) float, m
        Origin in J, snapped onto the scapula when it lies on the scapula.
    p_H_insertion_table, p_J_origin_table : (3,) float, m
        The table points scaled to this anatomy before snapping.
    insertion_snap_m, origin_snap_m : float, m
        Distance moved by snapping (0 for points on bodies without a mesh
        in J: forearm, thorax, clavicle).
    initial_direction : (3,) float
        The thesis's initial string direction at the insertion (unit, J at
        rest); it decides which side of a bone the path goes round.
    """

    id: str
    name: str
    muscle: str
    group: str
    pcsa_m2: float
    fmax_N: float
    insertion_body: str
    origin_body: str
    p_H_insertion: np.ndarray
    p_J_origin: np.ndarray
    p_H_insertion_table: np.ndarray
    p_J_origin_table: np.ndarray
    insertion_snap_m: float
    origin_snap_m: float
    initial_direction: np.ndarray
    table4_label: str = field(default="")

    @property
    def is_rotator_cuff(self) -> bool:
        return self.group == "rotator_cuff"

    @property
    def snap_distance_m(self) -> float:
        """Largest of the insertion and origin snap distances, m."""
        return max(self.insertion_snap_m, self.origin_snap_m)


def default_muscle_table_path() -> Path:
    """Path of the packaged 27-segment thesis table."""
    return Path(str(resources.files("shoulder_drake") / "data" / "muscle_segments.csv"))


def _body(raw: str, where: str) -> str:
    token = raw.strip().strip('"').split()[0].lower() if raw.strip() else ""
    if token not in BODIES:
        raise InputError(f"{where} must name one of {list(BODIES)}, given {raw!r}.")
    return token


def read_muscle_table(path: str | Path | None = None) -> tuple[MuscleRow, ...]:
    """Read and validate a muscle table in the schema of the default CSV.

    Parameters
    ----------
    path : str or Path, optional
        CSV file; default the packaged thesis table.

    Returns
    -------
    tuple of MuscleRow, in file order.

    Raises
    ------
    InputError
        Missing file or columns, duplicate ids, non-finite or non-positive
        numbers, unknown bodies or groups, zero initial direction.
    """
    p = Path(path) if path is not None else default_muscle_table_path()
    if not p.is_file():
        raise InputError(f"muscle_table file does not exist: {str(p)!r}.")
    with p.open(newline="") as fh:
        reader = csv.DictReader(fh)
        columns = reader.fieldnames or []
        missing = [c for c in REQUIRED_COLUMNS if c not in columns]
        if missing:
            raise InputError(
                f"muscle_table {str(p)!r} lacks columns {missing}; required columns are "
                f"{list(REQUIRED_COLUMNS)}, found {columns}."
            )
        rows = list(reader)
    if not rows:
        raise InputError(f"muscle_table {str(p)!r} has no rows.")
    out: list[MuscleRow] = []
    seen: set[str] = set()
    for k, r in enumerate(rows, start=2):
        where = f"muscle_table {p.name} line {k}"
        mid = (r["id"] or "").strip()
        if not mid:
            raise InputError(f"{where}: empty id.")
        if mid in seen:
            raise InputError(f"{where}: duplicate id {mid!r}.")
        seen.add(mid)

        def num(col: str) -> float:
            try:
                v = float(r[col])
            except (TypeError, ValueError):
                raise InputError(f"{where} ({mid}): column {col} must be a number, given {r[col]!r}.") from None
            if not np.isfinite(v):
                raise InputError(f"{where} ({mid}): column {col} must be finite, given {r[col]!r}.")
            return v

        pcsa = num("pcsa_mm2")
        if pcsa <= 0:
            raise InputError(f"{where} ({mid}): pcsa_mm2 must be positive, given {pcsa:g}.")
        group = r["group"].strip()
        if group not in GROUPS:
            raise InputError(f"{where} ({mid}): group must be one of {list(GROUPS)}, given {group!r}.")
        ins_body = _body(r["insertion_body"], f"{where} ({mid}): insertion_body")
        org_body = _body(r["origin_body"], f"{where} ({mid}): origin_body")
        if ins_body not in ("humerus", "forearm"):
            raise InputError(f"{where} ({mid}): insertion_body must be humerus or forearm, given {ins_body!r}.")
        if org_body in ("humerus", "forearm"):
            raise InputError(f"{where} ({mid}): origin_body must be on the trunk side, given {org_body!r}.")
        d = np.array([num("init_dir_x"), num("init_dir_y"), num("init_dir_z")])
        if np.linalg.norm(d) < 1e-9:
            raise InputError(f"{where} ({mid}): initial direction must be non-zero, given {d.tolist()}.")
        out.append(MuscleRow(
            id=mid, name=r["name"].strip(), muscle=r["muscle"].strip(), group=group,
            pcsa_mm2=pcsa, insertion_body=ins_body, origin_body=org_body,
            insertion=np.array([num("ins_x"), num("ins_y"), num("ins_z")]),
            origin=np.array([num("org_x"), num("org_y"), num("org_z")]),
            initial_direction=d / np.linalg.norm(d),
            table4_label=(r.get("table4_label") or "").strip(),
        ))
    return tuple(out)


__all__ = [
    "MuscleRow", "MuscleSegment", "read_muscle_table", "default_muscle_table_path",
    "SPECIFIC_TENSION_PA", "REQUIRED_COLUMNS", "BODIES",
]
