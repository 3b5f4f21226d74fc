"""A sweep's results on disk: a folder of Parquet part files, one per finished task, and a manifest.

Layout of ``DIR``::

    sweep.json                 the manifest: spec (canonical, SI), spec key, version, case and group counts
    parts/part-000123.parquet  the rows of group 123, written whole and atomically (temp name, then rename)
    .sweep.lock                held (flock) while a run writes into DIR: two runs never write the same folder

Resuming reads the ``case_id`` column of every part (checked: readable,
the columns a part must have, ids of this sweep); a damaged part is logged,
removed and its group computed again.  So a killed run loses at most the
groups in flight, and rerunning the same spec into the same folder skips
every finished case.  A different spec in a folder that holds parts is a
named error (never a mix).

pandas and pyarrow are imported lazily (optional extra ``[scale]``): a
clear error names the extra when they are missing.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Iterator

from .. import _json
from .._cache import _write_then_move
from .._log import get_logger
from .._version import __version__
from ..errors import InputError

log = get_logger(__name__)

MANIFEST = "sweep.json"
PARTS = "parts"
LOCK = ".sweep.lock"
#: Columns every part file must carry (the rest follow the StudyRow of the version that wrote it).
REQUIRED_COLUMNS = ("case_id", "group", "case_status")
#: Columns that differ between runs of the same case (timings); identity checks leave them out.
TIME_PREFIX = "time_"
EXTRA = "scale"


def require_scale(what: str = "this"):
    """(pandas, pyarrow.parquet), or an InputError naming the ``[scale]`` extra."""
    try:
        import pandas as pd
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise InputError(f"{what} needs pandas and pyarrow: pip install 'shoulder_drake[{EXTRA}]' "
                         f"(missing: {exc.name}).") from None
    return pd, pq


def part_path(out: Path, index: int) -> Path:
    return Path(out) / PARTS / f"part-{index:06d}.parquet"


def write_part(out: Path, index: int, rows) -> Path:
    """One group's rows as a Parquet file, atomically (a temp file beside it, then ``os.replace``)."""
    pd, pq = require_scale("writing sweep results")
    import pyarrow as pa

    table = pa.Table.from_pandas(pd.DataFrame(list(rows)), preserve_index=False)
    return _write_then_move(part_path(out, index), lambda tmp: pq.write_table(table, tmp))


def manifest(sweep) -> dict:
    return {"format": "shoulder_drake sweep 1", "shoulder_drake_version": __version__, "spec_key": sweep.key,
            "n_cases": sweep.n_cases, "shape": sweep.shape, "spec": sweep.to_dict()}


def prepare(out: Path, sweep) -> None:
    """Write the manifest (or check that the one present is this sweep's) before any work."""
    m = Path(out) / MANIFEST
    mine = manifest(sweep)
    if m.exists():
        try:
            old = json.loads(m.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"--out {str(out)!r} holds an unreadable {MANIFEST} ({exc}); "
                             "use another folder.") from None
        if old.get("spec_key") != mine["spec_key"]:
            raise InputError(f"--out {str(out)!r} holds the results of another sweep (spec key {old.get('spec_key')}, "
                             f"this one {mine['spec_key']}); use another folder to keep both.")
        return
    if (Path(out) / PARTS).is_dir() and any((Path(out) / PARTS).iterdir()):
        raise InputError(f"--out {str(out)!r} holds part files but no {MANIFEST}; use another folder.")
    _write_then_move(m, lambda tmp: tmp.write_text(_json.dumps(mine), encoding="utf-8"))


def finished_cases(out: Path, n_cases: int) -> set[int]:
    """Case ids already in the part files (damaged parts are removed, their cases count as not done).

    Call it holding :func:`run_lock`: it also removes the temp files a killed writer left behind.
    """
    folder = Path(out) / PARTS
    if not folder.is_dir():
        return set()
    _, pq = require_scale("resuming a sweep")
    for f in folder.glob(".part-*"):  # temp files of a killed writer (the run lock is held: none is ours)
        with contextlib.suppress(OSError):
            f.unlink()
    done: set[int] = set()
    for f in sorted(folder.glob("part-*.parquet")):
        try:
            t = pq.read_table(f, columns=list(REQUIRED_COLUMNS))
            ids = t.column("case_id").to_pylist()
            if any(not isinstance(i, int) or not 0 <= i < n_cases for i in ids) or len(set(ids)) != len(ids):
                raise ValueError("case ids outside this sweep or repeated")
        except Exception as exc:  # noqa: BLE001 - any damage means: compute that group again
            log.warning("sweep: part %s is damaged (%s): removed, its cases run again", f.name, exc)
            with contextlib.suppress(OSError):
                f.unlink()
            continue
        done.update(ids)
    return done


@contextlib.contextmanager
def run_lock(out: Path) -> Iterator[None]:
    """Hold ``DIR/.sweep.lock`` for the run; a second run into the same folder is refused at once."""
    fh = open(Path(out) / LOCK, "a+")
    try:
        try:
            import fcntl

            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise InputError(f"--out {str(out)!r}: another sweep is writing into this folder now.") from None
        except ImportError:  # pragma: no cover - Windows: no lock, parts are still atomic
            pass
        yield
    finally:
        fh.close()


def load_results(out: str | os.PathLike):
    """The sweep's rows in ``out`` as a pandas DataFrame, one row per finished case, sorted by ``case_id``.

    Raises
    ------
    InputError
        ``out`` holds no sweep (no manifest), or a part file cannot be read.
    """
    pd, pq = require_scale("load_results")
    out = Path(out)
    if not (out / MANIFEST).is_file():
        raise InputError(f"{str(out)!r} holds no sweep results (no {MANIFEST}).")
    frames = []
    for f in sorted((out / PARTS).glob("part-*.parquet")) if (out / PARTS).is_dir() else []:
        try:
            frames.append(pq.read_table(f).to_pandas())
        except Exception as exc:  # noqa: BLE001
            raise InputError(f"sweep part {str(f)!r} cannot be read: {exc}") from None
    if not frames:
        return pd.DataFrame({c: [] for c in REQUIRED_COLUMNS})
    df = pd.concat(frames, ignore_index=True, sort=False)
    return df.sort_values("case_id", kind="stable").reset_index(drop=True)


def read_manifest(out: str | os.PathLike) -> dict:
    return json.loads((Path(out) / MANIFEST).read_text(encoding="utf-8"))


def compare_frames(a, b, *, skip_prefix: str = TIME_PREFIX) -> list[str]:
    """Columns (all but ``time_*``) in which two result frames differ, row by row by ``case_id``; [] if equal.

    NaN equals NaN; floats must be bit-identical (no tolerance: a case's
    numbers do not depend on where or in which grouping it ran).
    """
    pd, _ = require_scale("compare_frames")
    cols_a = [c for c in a.columns if not c.startswith(skip_prefix)]
    cols_b = [c for c in b.columns if not c.startswith(skip_prefix)]
    if set(cols_a) != set(cols_b):
        return sorted(set(cols_a) ^ set(cols_b))
    a = a.sort_values("case_id").reset_index(drop=True)
    b = b.sort_values("case_id").reset_index(drop=True)
    if len(a) != len(b) or not (a["case_id"].to_numpy() == b["case_id"].to_numpy()).all():
        return ["case_id"]
    bad = []
    for c in cols_a:
        x, y = a[c], b[c]
        same = (x == y) | (x.isna() & y.isna())
        if not bool(same.all()):
            bad.append(c)
    return bad


__all__ = ["load_results", "write_part", "finished_cases", "prepare", "run_lock", "compare_frames",
           "read_manifest", "require_scale", "MANIFEST", "PARTS"]
