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


__all__ = ["sdf_dir", "find_resource"]
