"""Locate the model files shipped with the package (``sdf/``).

In a source checkout or an editable install ``sdf/`` sits beside the
package; a wheel carries it inside the package as ``shoulder_drake/_sdf``
(see ``pyproject.toml``).
"""

from __future__ import annotations

from pathlib import Path

from .errors import ModelError

_PKG = Path(__file__).resolve().parent


def sdf_dir() -> Path:
    """The folder holding ``package.xml``, the SDFormat model and ``meshes/``."""
    for cand in (_PKG / "_sdf", _PKG.parent / "sdf"):
        if (cand / "package.xml").is_file():
            return cand
    raise ModelError(f"cannot find the shoulder_drake model folder (looked in {_PKG / '_sdf'} and "
                     f"{_PKG.parent / 'sdf'}); reinstall the package.")


def find_resource(relative: str) -> Path:
    """Absolute path of a file under the model folder, e.g. ``meshes/humerus.stl``."""
    p = sdf_dir() / relative
    if not p.exists():
        raise ModelError(f"packaged resource {relative!r} is missing (expected at {p}).")
    return p


#: Packaged copies of the reference tables (``shoulder_drake/data/reference``).
REFERENCE_TABLES = ("T1_stability_ratios", "T4_moment_arms", "T6_EMG_activity")


def reference_rows(table: str) -> dict[str, dict[str, str]]:
    """Rows of a packaged reference table by id (``T4-001``: {column: text}), citations included."""
    import csv

    if table not in REFERENCE_TABLES:
        from .errors import InputError

        raise InputError(f"table must be one of {list(REFERENCE_TABLES)}, given {table!r}.")
    with (_PKG / "data" / "reference" / f"{table}.csv").open(newline="") as fh:
        return {r["id"]: r for r in csv.DictReader(fh)}


def short_citation(row: dict[str, str]) -> str:
    """'Liu et al. 1997' from a reference row's ``source`` (first author and first year in it)."""
    import re

    src = row.get("source", "").strip().strip('"')
    m = re.search(r"\b(19|20)\d\d\b", src)
    head = src.split(",")[0].split()
    year = f" {m.group(0)}" if m else ""
    if len(head) > 3:  # no author list: the source starts with the title
        return " ".join(head[:5]) + " ..." + year
    return f"{head[0] if head else '?'} et al.{year}"


__all__ = ["sdf_dir", "find_resource", "reference_rows", "short_citation", "REFERENCE_TABLES"]
