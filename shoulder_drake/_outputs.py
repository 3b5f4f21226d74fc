"""Output folders: checked before any work, filled atomically.

:func:`check_out_dir` refuses an output path that cannot work (empty, an
existing file, a path below a file, a folder that cannot be written) before
a study spends any time.  :func:`atomic_outputs` gives a private temporary
folder beside the target; on success its files are moved into the target
under a lock, so two runs writing into the same folder never leave a mix of
their files (the last run to finish wins, whole), and a failed or
interrupted run leaves the target as it was.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import InputError


def check_out_dir(out: str | os.PathLike, argument: str = "out") -> Path:
    """Validate an output folder path; returns it as a ``Path`` (not created yet).

    Raises
    ------
    InputError
        Empty path, an existing file, a path below a file, or a folder whose
        parent cannot be written.
    """
    if out is None or str(out).strip() == "":
        raise InputError(f"{argument} must name an output folder, given {str(out)!r}.")
    p = Path(out).expanduser()
    if p.exists() and not p.is_dir():
        raise InputError(f"{argument} {str(out)!r} is an existing file, not a folder.")
    anc = p if p.exists() else next((a for a in p.parents if a.exists()), Path("."))
    if not anc.is_dir():
        raise InputError(f"{argument} {str(out)!r} lies below {str(anc)!r}, which is a file.")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(f"{argument} {str(out)!r} cannot be written (no write permission on {str(anc)!r}).")
    try:  # os.access is not the whole truth (read-only mounts, root): probe
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".probe"):
            pass
    except OSError as exc:
        raise InputError(f"{argument} {str(out)!r} cannot be written: {exc.strerror or exc}.") from None
    return p


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    fh = open(folder / ".shoulder_drake.lock", "a+")
    try:
        try:
            import fcntl

            fcntl.flock(fh, fcntl.LOCK_EX)
        except ImportError:  # pragma: no cover - Windows: moves are still per-file atomic
            pass
        yield
    finally:
        fh.close()


@contextlib.contextmanager
def atomic_outputs(out: str | os.PathLike) -> Iterator[Path]:
    """``with atomic_outputs(out) as tmp:`` write files into ``tmp``; they appear in ``out`` together on success."""
    target = check_out_dir(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target))
    try:
        yield tmp
        with _locked(target):
            for f in sorted(tmp.iterdir()):
                dest = target / f.name
                if f.is_dir() and dest.is_dir():
                    shutil.rmtree(dest)
                os.replace(f, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


__all__ = ["check_out_dir", "atomic_outputs"]
