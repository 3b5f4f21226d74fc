"""Logging and progress for the whole package (one logger tree, ``shoulder_drake``).

Library code logs to ``get_logger(__name__)`` and never prints; the CLI
(:func:`configure`) decides what reaches the terminal.  Drake's own
messages (pydrake routes its C++ log to the Python logger ``drake``) are
sent through the same handler and level, so ``--quiet`` silences them too.
Long loops use :func:`progress`: a tqdm bar on stderr while INFO is
enabled, nothing otherwise.
"""

from __future__ import annotations

import logging
import sys
from typing import Iterable, Iterator, TypeVar

ROOT = "shoulder_drake"
T = TypeVar("T")


def get_logger(name: str = ROOT) -> logging.Logger:
    """The package logger for a module (``__name__``), always below ``shoulder_drake``."""
    if name != ROOT and not name.startswith(ROOT + "."):
        name = f"{ROOT}.{name}"
    return logging.getLogger(name)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"{record.levelname.lower()}: {msg}"
        return msg


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time (tests and tools swap it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


_HANDLER: logging.Handler | None = None
_LEVEL: int | None = None


def configure(verbosity: int = 0) -> None:
    """Send package and Drake messages to stderr: -1 errors only, 0 progress (INFO), 1 debug.

    Idempotent: calling it again only changes the level.
    """
    global _HANDLER, _LEVEL
    level = {-1: logging.ERROR, 0: logging.INFO}.get(verbosity, logging.DEBUG if verbosity > 0 else logging.ERROR)
    if _HANDLER is None:
        _HANDLER = _StderrHandler()
        _HANDLER.setFormatter(_Formatter())
    for name in (ROOT, "drake"):
        lg = logging.getLogger(name)
        if _HANDLER not in lg.handlers:
            lg.addHandler(_HANDLER)
        lg.propagate = False
        lg.setLevel(level)
    _LEVEL = level
    # pydrake forwards its C++ log to the "drake" logger and syncs its threshold with
    # that logger's level, so Drake's INFO lines follow --quiet/--verbose too.


def follow_drake() -> None:
    """Re-apply the configured level to Drake's logger.

    Importing pydrake resets its ``drake`` logger to INFO; the modules that
    import pydrake call this right after, so ``--quiet`` also silences Drake.
    """
    if _LEVEL is not None:
        lg = logging.getLogger("drake")
        lg.setLevel(_LEVEL)
        if _HANDLER is not None and _HANDLER not in lg.handlers:
            lg.addHandler(_HANDLER)
        lg.propagate = False


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str = "",
             logger: logging.Logger | None = None, min_items: int = 2) -> Iterator[T]:
    """Iterate with a tqdm bar on stderr when ``logger`` (default the package's) shows INFO.

    The bar is left out when the loop has fewer than ``min_items`` items or
    stderr is not a terminal and the caller runs quietly.
    """
    lg = logger or get_logger()
    n = total if total is not None else (len(iterable) if hasattr(iterable, "__len__") else None)  # type: ignore[arg-type]
    if not lg.isEnabledFor(logging.INFO) or (n is not None and n < min_items) or not _HANDLER:
        yield from iterable
        return
    from tqdm import tqdm

    with tqdm(iterable, total=n, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True,
              disable=None) as bar:
        yield from bar


class Bar:
    """A :func:`progress` bar advanced from callbacks (pool results arrive by callback, not by iterating).

    ``Bar(total, desc=..., show=True)``; ``advance(k)`` after each result, ``close()`` at the end.
    """

    def __init__(self, total: int, *, desc: str = "", show: bool = True, logger: logging.Logger | None = None):
        self._it = iter(progress(range(total), total=total, desc=desc, logger=logger)) if show else iter(())
        next(self._it, None)  # starts the bar at 0

    def advance(self, k: int = 1) -> None:
        for _ in range(k):
            next(self._it, None)

    def close(self) -> None:
        close = getattr(self._it, "close", None)
        if close is not None:
            close()


__all__ = ["get_logger", "configure", "follow_drake", "progress", "Bar", "ROOT"]
