"""Shared fixtures.

The test session never touches the user's cache: before anything imports
shoulder_drake, ``SHOULDER_DRAKE_CACHE`` points at a temporary folder made
for this session (deleted at the end), so every cache entry the tests use
is built by them.  Set ``SHOULDER_DRAKE_TEST_CACHE`` to a folder to reuse
one between runs instead (local iteration; CI never sets it).

The default anatomy, the contact plant and a small wrapped sweep are built
once per session.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

_OWN_CACHE: str | None = None
if os.environ.get("SHOULDER_DRAKE_TEST_CACHE"):
    os.environ["SHOULDER_DRAKE_CACHE"] = os.environ["SHOULDER_DRAKE_TEST_CACHE"]
else:
    _OWN_CACHE = tempfile.mkdtemp(prefix="shoulder_drake_test_cache_")
    os.environ["SHOULDER_DRAKE_CACHE"] = _OWN_CACHE
os.environ.pop("NUMBA_CACHE_DIR", None)  # follow the session cache (set when _asfe_kernel is imported)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import shoulder_drake as sd  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_TABLE = ROOT / "shoulder_drake" / "data" / "muscle_segments.csv"


def pytest_sessionfinish(session, exitstatus):
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


@pytest.fixture
def jit_only(monkeypatch):
    """No install-time kernels (shoulder_drake._aot), here and in the processes started from here: every
    kernel call goes to numba, as on an install where the build step failed."""
    from shoulder_drake import _aot

    monkeypatch.setenv(_aot.ENV, "0")
    monkeypatch.setattr(_aot, "_MODULE_STATE", {})
    monkeypatch.setattr(_aot, "_KERNELS", {})


@pytest.fixture(scope="session")
def anatomy() -> sd.Anatomy:
    return sd.load_anatomy()


@pytest.fixture(scope="session")
def contact_plant(anatomy):
    """The default anatomy's contact plant (intact articular parameters)."""
    from shoulder_drake.contact.plant import build_plant

    return build_plant(anatomy)


@pytest.fixture(scope="session")
def scaption_sweep(anatomy) -> list:
    """MusclePaths at 0, 30 and 60 deg scapular-plane elevation."""
    return sd.wrap_many(anatomy, [sd.Pose(0.0, e, 0.0) for e in np.radians([0.0, 30.0, 60.0])])


def default_table() -> tuple[list[dict], list[str]]:
    """Rows (dicts of text) and column names of the packaged muscle table."""
    import csv

    with DEFAULT_TABLE.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return list(reader), list(reader.fieldnames or [])


def write_csv(path: Path, rows, columns) -> Path:
    """Rows (dicts) under ``columns`` as a CSV file at ``path``."""
    import csv

    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    return path


def write_table(path: Path, edit=None, columns=None) -> Path:
    """A copy of the packaged muscle table at ``path``, after ``edit({id: row})`` changed its rows in place
    (``columns``: the columns to write, default the packaged ones)."""
    rows, cols = default_table()
    if edit is not None:
        edit({r["id"]: r for r in rows})
    return write_csv(path, rows, columns or cols)


@pytest.fixture
def muscle_table(tmp_path):
    """``muscle_table(edit=None, name="table.csv")`` writes an edited copy of the packaged table; returns its path."""
    def make(edit=None, name: str = "table.csv") -> Path:
        return write_table(tmp_path / name, edit)

    return make
