"""Import an optional dependency or say which extra installs it."""

from __future__ import annotations

import importlib

from ..errors import ModelError


def need(module: str, extra: str):
    """``importlib.import_module(module)``, or a ModelError naming ``pip install 'shoulder_drake[extra]'``."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ModelError(f"{module} is needed for this (pip install 'shoulder_drake[{extra}]'): {exc}") from None
    if module == "opensim" and not getattr(mod, "_shoulder_drake_quiet", False):
        # OpenSim logs into ./opensim.log by default: a library must not write into the
        # user's working folder.  Its console messages stay (warnings and errors matter).
        mod.Logger.removeFileSink()
        mod._shoulder_drake_quiet = True
    return mod


__all__ = ["need"]
