"""The muscle table: 27 segments with PCSA, attachments and initial directions.

The default table is the thesis's Tables 3 and 4 (``data/muscle_segments.csv``,
source in ``data/README.md``).  Attachment coordinates in the table are in
frame J at rest, normalised by humerus length; :func:`read_muscle_table`
returns them as read and the anatomy loader scales them to metres.

The reader refuses, with one line naming the row id, column and value:
a file that is not UTF-8 CSV, missing columns, empty or duplicate ids,
non-numeric or non-finite numbers, non-positive PCSA, unknown bodies or
groups, a zero initial direction, a coordinate beyond
:data:`COORDINATE_BOUND` humerus lengths from the joint centre, and an
insertion within :data:`MIN_ATTACHMENT_SEPARATION` of its origin.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .._repr import summary_repr
from ..errors import InputError

#: Specific tension used by the thesis (Fmax = k * PCSA), N/m^2 (0.8 N/mm^2).
SPECIFIC_TENSION_PA = 0.8e6

#: Optional column: a segment's own Fmax, N (empty or missing: SPECIFIC_TENSION_PA x PCSA).
FMAX_COLUMN = "fmax_given_N"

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

#: Largest accepted |coordinate| of an attachment, in humerus lengths.  The
#: farthest default point (the triceps insertion on the ulna) is 0.92; a
#: shoulder muscle attaching three humerus lengths (~1 m) from the joint
#: is a typo or a table in millimetres.
COORDINATE_BOUND = 3.0

#: Smallest accepted insertion-origin distance, in humerus lengths (~0.3 mm):
#: a segment of zero length has no line of action.
MIN_ATTACHMENT_SEPARATION = 1e-3


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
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
    fmax_N: float | None = None  # the table's own Fmax, N (None: SPECIFIC_TENSION_PA x PCSA)

    __repr__ = summary_repr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class MuscleSegment:
    """A muscle segment of the model, in SI units.

    Attributes
    ----------
    id, name, muscle, group : str
        ``group`` is ``rotator_cuff``, ``deltoid`` or ``other``.
    pcsa_m2 : float, m^2
    fmax_N : float, N; the table's ``fmax_given_N`` column where given, else ``SPECIFIC_TENSION_PA * pcsa_m2``.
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

    __repr__ = summary_repr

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


def _read_rows(p: Path) -> list[dict]:
    """The rows of a CSV as dicts; InputError for unreadable text or missing columns."""
    try:
        # utf-8-sig: spreadsheet programs often prepend a byte-order mark.
        with p.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            columns = reader.fieldnames or []
            missing = [c for c in REQUIRED_COLUMNS if c not in columns]
            if missing:
                raise InputError(
                    f"muscle_table {str(p)!r} lacks columns {missing}; required columns are "
                    f"{list(REQUIRED_COLUMNS)}, found {columns}."
                )
            return list(reader)
    except UnicodeDecodeError as exc:
        raise InputError(f"muscle_table {str(p)!r} is not a UTF-8 CSV (undecodable byte at offset "
                         f"{exc.start}); save it as UTF-8.") from None
    except csv.Error as exc:
        raise InputError(f"muscle_table {str(p)!r} is not a readable CSV: {exc}.") from None


def read_muscle_table(path: str | Path | None = None) -> tuple[MuscleRow, ...]:
    """Read and validate a muscle table in the schema of the default CSV.

    Parameters
    ----------
    path : str or Path, optional
        CSV file (UTF-8); default the packaged thesis table.

    Returns
    -------
    tuple of MuscleRow, in file order.

    Raises
    ------
    InputError
        Any of the problems listed in the module docstring; the message
        names the file line, row id, column and value.
    """
    p = Path(path) if path is not None else default_muscle_table_path()
    if not p.is_file():
        raise InputError(f"muscle_table file does not exist: {str(p)!r}.")
    rows = _read_rows(p)
    if not rows:
        raise InputError(f"muscle_table {str(p)!r} has no rows.")
    out: list[MuscleRow] = []
    seen: set[str] = set()
    for k, r in enumerate(rows, start=2):
        out.append(_parse_row(r, f"muscle_table {p.name} line {k}", seen))
        seen.add(out[-1].id)
    return tuple(out)


def _parse_row(r: dict, line: str, seen: set[str]) -> MuscleRow:
    """One validated row; ``line`` locates it in messages, ``seen`` holds the ids before it."""

    def cell(col: str) -> str:
        # A short row leaves None in its missing cells.
        return (r.get(col) or "").strip()

    mid = cell("id")
    if not mid:
        raise InputError(f"{line}: column id is empty; every row needs a segment id.")
    if mid in seen:
        raise InputError(f"{line}: column id value {mid!r} duplicates an earlier row; ids must be unique.")
    where = f"{line}, row {mid}"

    def num(col: str) -> float:
        try:
            v = float(cell(col))
        except ValueError:
            raise InputError(f"{where}: column {col} must be a number, given {r.get(col)!r}.") from None
        if not np.isfinite(v):
            raise InputError(f"{where}: column {col} must be finite, given {r.get(col)!r}.")
        return v

    def point(prefix: str) -> np.ndarray:
        cols = [f"{prefix}_{a}" for a in "xyz"]
        p = np.array([num(c) for c in cols])
        for c, v in zip(cols, p):
            if abs(v) > COORDINATE_BOUND:
                raise InputError(f"{where}: column {c} must lie within +-{COORDINATE_BOUND:g} (humerus lengths, "
                                 f"normalised coordinates), given {r.get(c)!r}.")
        return p

    pcsa = num("pcsa_mm2")
    if pcsa <= 0:
        raise InputError(f"{where}: column pcsa_mm2 must be positive (mm^2), given {r.get('pcsa_mm2')!r}.")
    fmax = None
    # Optional: a table may give a segment its own Fmax.  (The default table's ``fmax_N`` column is the
    # derived 0.8 MPa x PCSA, for reading; it is ignored, so a table that only changes PCSA still scales Fmax.)
    if (r.get(FMAX_COLUMN) or "").strip():
        fmax = num(FMAX_COLUMN)
        if fmax <= 0:
            raise InputError(f"{where}: column {FMAX_COLUMN} must be positive (N) or empty, "
                             f"given {r.get(FMAX_COLUMN)!r}.")
    group = cell("group")
    if group not in GROUPS:
        raise InputError(f"{where}: column group must be one of {list(GROUPS)}, given {group!r}.")
    ins_body = _body(cell("insertion_body"), f"{where}: column insertion_body")
    org_body = _body(cell("origin_body"), f"{where}: column origin_body")
    if ins_body not in ("humerus", "forearm"):
        raise InputError(f"{where}: column insertion_body must be humerus or forearm, given {ins_body!r}.")
    if org_body in ("humerus", "forearm"):
        raise InputError(f"{where}: column origin_body must be on the trunk side "
                         f"(scapula, clavicle, thorax), given {org_body!r}.")
    insertion, origin = point("ins"), point("org")
    gap = float(np.linalg.norm(insertion - origin))
    if gap < MIN_ATTACHMENT_SEPARATION:
        raise InputError(f"{where}: columns ins_x..ins_z {insertion.tolist()} lie {gap:.2g} humerus lengths from "
                         f"org_x..org_z {origin.tolist()}; insertion and origin must be at least "
                         f"{MIN_ATTACHMENT_SEPARATION:g} apart.")
    d = np.array([num("init_dir_x"), num("init_dir_y"), num("init_dir_z")])
    if np.linalg.norm(d) < 1e-9:
        raise InputError(f"{where}: columns init_dir_x..init_dir_z must be a non-zero direction, "
                         f"given {d.tolist()}.")
    return MuscleRow(
        id=mid, name=cell("name"), muscle=cell("muscle"), group=group,
        pcsa_mm2=pcsa, insertion_body=ins_body, origin_body=org_body,
        insertion=insertion, origin=origin, initial_direction=d / np.linalg.norm(d),
        table4_label=cell("table4_label"), fmax_N=fmax,
    )


__all__ = [
    "MuscleRow", "MuscleSegment", "read_muscle_table", "default_muscle_table_path",
    "SPECIFIC_TENSION_PA", "FMAX_COLUMN", "REQUIRED_COLUMNS", "BODIES", "COORDINATE_BOUND", "MIN_ATTACHMENT_SEPARATION",
]
