"""Kernels compiled ahead of time, at install: the numba kernels of the product path, built into an extension module.

A numba kernel is compiled on its first call in a new cache (~20 s of CPU for
the string solver and ASFE) and, even when cached, costs every new process
~0.4 s to load numba's compiler and its cache entries.  So ``pip install``
builds the kernels the main job calls into one extension module,
``shoulder_drake._aot_kernels`` (:mod:`shoulder_drake._aot_build`, run by the
build hook ``hatch_build.py``), and :func:`kernel` hands them out: a call
whose arguments have exactly the exported types runs the built code; any
other call, a module that was not built, or one built from other sources,
runs the numba kernel as before (compiled on first use, same results).
``SHOULDER_DRAKE_AOT=0`` turns the built module off.

The built code is the same numba compilation of the same functions, so its
results are the JIT's to the bit (``tests/test_aot.py``); nothing here
imports numba.  It is built for a generic CPU of the platform by default (the
same speed here, and a wheel or a shared install runs on any machine of the
platform); a module built for one machine's CPU (``SHOULDER_DRAKE_AOT_CPU=host``)
records that machine (:func:`machine_key`) and is used only there.  The
module also records numpy's major version: numpy 1 and 2 differ in their C
layout, and a module built against one gives wrong answers under the other
(measured), so a module for another numpy (:func:`numpy_major`) is not used.

Argument types, one token each: ``f8``, ``i8``, ``b1`` scalars;
``f8:2`` a C-contiguous float64 array of 2 dimensions (``w``: the kernel
writes into it, so it must be writeable); ``f8:3*2`` a tuple of two such
arrays.  The built code checks nothing itself (a wrong dtype is a crash, a
wrong layout a wrong answer), so every call is matched against its types
here first.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ._log import get_logger

log = get_logger(__name__)

#: Environment variable: "0" ignores the built module (every kernel runs through numba).
ENV = "SHOULDER_DRAKE_AOT"
#: Name of the built extension module (in this package).
MODULE = "_aot_kernels"


@dataclass(frozen=True)
class Export:
    """One exported kernel: ``function`` of ``module`` for one set of argument types.

    Attributes
    ----------
    name : str
        Name in the built module.
    module, function : str
        The numba kernel (``module`` relative to this package).
    args : tuple of str
        Argument types (tokens, see the module docstring).
    returns : tuple of str
        Types of the returned tuple's items.
    """

    name: str
    module: str
    function: str
    args: tuple[str, ...]
    returns: tuple[str, ...]


def _t(spec: str) -> tuple[str, ...]:
    return tuple(spec.split())


#: The kernels the main job calls, with the argument types its callers pass.
EXPORTS: tuple[Export, ...] = (
    Export("solve_loop_2", ".wrapping._solve_kernel", "solve_loop",
           _t("f8:2w f8:2 f8:2 b1:1 b1:1 i8:1 i8 f8:3*2 f8:2 f8:1 f8:1 f8:3 f8:1 i8:1 f8:3 f8:1 f8:2 i8:1 f8:3 f8:1 "
              "f8:1 f8:1 b1:2 f8 i8 f8 f8 f8 i8"), _t("f8:2 i8:1 b1:1 b1:1")),
    Export("evaluate_field", ".wrapping._field_kernel", "evaluate_field", _t("f8:3 f8:1 f8 f8 f8:2"),
           _t("f8:1 f8:2")),
    Export("exit_lines", ".wrapping.exits", "exit_lines", _t("f8:2 i8:1 i8:1 i8:1 f8:3 f8:1 f8 f8 f8:2 f8"),
           _t("f8:2 f8:2")),
    Export("span_ends", ".wrapping.exits", "span_ends", _t("b1:2 i8:1 i8:1"), _t("i8:1 i8:1 b1:1")),
    Export("run_one", ".forces._asfe_kernel", "run_one",
           _t("f8:2 f8:1 b1:1 f8:1 f8:1 f8:1 f8 f8 f8 i8 i8 f8 f8 f8 f8 f8"), _t("f8:1 i8 i8")),
)

#: Source files whose code or constants the kernels carry (numba freezes module globals at compile time), and the
#: build script (its settings shape the code).  ``tests/test_aot.py`` checks that the kernels import nothing else.
SOURCES = ("wrapping/_solve_kernel.py", "wrapping/_field_kernel.py", "wrapping/_string_kernel.py", "wrapping/exits.py",
           "wrapping/solver.py", "anatomy/sheaths.py", "forces/_asfe_kernel.py", "_aot_build.py")

_DTYPES = {"f8": np.dtype(np.float64), "i8": np.dtype(np.int64), "b1": np.dtype(np.bool_)}
_HERE = Path(__file__).resolve().parent


def _key(text: bytes) -> int:
    return int.from_bytes(hashlib.sha256(text).digest()[:8], "little") >> 1


def numpy_major() -> int:
    """numpy's major version here (a module built against another one is not used)."""
    return int(np.__version__.split(".")[0])


def source_key(root: Path = _HERE) -> int:
    """63-bit hash of :data:`SOURCES` (their bytes) and :data:`EXPORTS`: what a built module must match (numpy's
    version and the CPU are recorded and checked apart, :func:`numpy_major`, :func:`machine_key`)."""
    text = [f"{EXPORTS!r}\n".encode()]
    text += [rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0" for rel in SOURCES]
    return _key(b"".join(text))


def machine_key() -> int | None:
    """63-bit hash of this machine's CPU as LLVM compiles for it (its name and enabled features), or None if it
    cannot be told.

    A module built for a named CPU (``host``, ``skylake``, ...) records it and is used only where it matches: on
    another processor its instructions may not exist (a crash, not an error).  Modules built for a generic CPU
    record 0 and fit anywhere.  Read through llvmlite (numba's code generator, ~0.1 s to import; only when a
    module records a CPU); without it, from the first processor of ``/proc/cpuinfo`` (model and flags).
    """
    try:
        import llvmlite.binding as llvm

        feats = sorted(k for k, on in llvm.get_host_cpu_features().items() if on)
        text = "\n".join([platform.machine(), "llvm", llvm.get_host_cpu_name(), *feats])
    except Exception:  # noqa: BLE001 - no llvmlite, or it cannot tell: the operating system's report instead
        found = []
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    if line.startswith(("model name", "flags", "Features", "CPU part", "cpu\t", "processor\t")):
                        found.append(line.strip())
                    elif not line.strip() and found:
                        break  # the first processor is enough
        except OSError:
            pass
        if not any(f.startswith(("flags", "Features")) for f in found):
            return None  # nothing that tells one CPU's instructions from another's
        text = "\n".join([platform.machine(), "cpuinfo", *found])
    return _key(text.encode())


_I8 = (-(2 ** 63), 2 ** 63 - 1)


def _scalar(token: str, x: Any) -> Any:
    """x as the Python scalar for ``token``, or None if it is not one (or does not fit it exactly)."""
    if token == "b1":
        return bool(x) if isinstance(x, (bool, np.bool_)) else None
    if isinstance(x, (bool, np.bool_)):
        return None
    if token == "i8":
        if not isinstance(x, (int, np.integer)):
            return None
        x = int(x)
        return x if _I8[0] <= x <= _I8[1] else None
    if isinstance(x, (int, np.integer)):
        try:
            return float(x)
        except OverflowError:
            return None
    # float64 and narrower convert exactly; numpy's longdouble would be rounded, so numba takes it
    return float(x) if isinstance(x, (float, np.float64, np.float32, np.float16)) else None


def _array_ok(token: str, x: Any) -> bool:
    dt, _, nd = token.partition(":")
    writes = nd.endswith("w")
    return (type(x) is np.ndarray and x.dtype == _DTYPES[dt] and x.ndim == int(nd.rstrip("w"))
            and x.flags.c_contiguous and x.flags.aligned and (x.flags.writeable or not writes))


def match(args_spec: tuple[str, ...], args: tuple) -> tuple | None:
    """The arguments as the built code takes them (scalars converted), or None if their types differ from the spec."""
    if len(args) != len(args_spec):
        return None
    out = []
    for token, x in zip(args_spec, args):
        if ":" not in token:
            x = _scalar(token, x)
            if x is None:
                return None
        elif "*" in token:
            item, _, n = token.partition("*")
            if type(x) is not tuple or len(x) != int(n) or not all(_array_ok(item, a) for a in x):
                return None
        elif not _array_ok(token, x):
            return None
        out.append(x)
    return tuple(out)


_MODULE_STATE: dict[str, Any] = {}


def built_module() -> Any | None:
    """The built extension module, if it is there, importable, switched on and built from these sources; else None.

    Why it is not used is logged once: a warning if it is there but built for other sources, another numpy or
    another machine (rebuild it), info otherwise.
    """
    if "module" in _MODULE_STATE:
        return _MODULE_STATE["module"]
    mod, why, stale = None, "", False
    if os.environ.get(ENV, "1").strip() == "0":
        why = f"{ENV}=0"
    else:
        try:
            mod = importlib.import_module(f"{__package__}.{MODULE}")
        except Exception as exc:  # noqa: BLE001 - ImportError, or a broken file's own error: numba instead
            why = f"not built or not loadable ({type(exc).__name__}: {exc})"
        else:
            why = _stale(mod)
            stale = bool(why)
            if stale:
                mod = None
    if mod is None:
        (log.warning if stale else log.info)(
            "compiled kernels: the install-time module is not used, %s; numba compiles the kernels on first use%s",
            why, " (rebuild with `python -m shoulder_drake._aot_build`, or reinstall)" if stale else "")
    _MODULE_STATE["module"] = mod
    return mod


def _stale(mod: Any) -> str:
    """Why the built module ``mod`` does not fit here ("" if it does)."""
    try:
        built, now = int(mod.source_key()), source_key()
        np_built = int(mod.numpy_major())
        machine = int(mod.machine_key())
    except Exception as exc:  # noqa: BLE001 - an older or damaged module
        return f"it does not say what it was built from ({type(exc).__name__}: {exc})"
    if np_built != numpy_major():
        return f"built against numpy {np_built}, this is numpy {np.__version__}"
    if built != now:
        return f"built from other sources (key {built}, these sources {now})"
    if machine != 0 and machine != machine_key():
        return "built for another CPU (or one that cannot be told here)"
    return ""


class Kernel:
    """A kernel: the built code for calls with the exported types, the numba kernel for any other call.

    Parameters
    ----------
    function : str
        ``module:function`` of the numba kernel, module relative to this package (imported only when needed).
    jit : str, optional
        The function of that module the other calls go to (default ``function``), e.g. one that checks
        numba's cache first.

    Attributes
    ----------
    jit_calls : int
        Calls that went to numba (a caller passing other types than exported ones shows up here).
    """

    def __init__(self, function: str, jit: str | None = None) -> None:
        self.module, _, self.function = function.partition(":")
        self.jit_function = jit or self.function
        self.exports = [e for e in EXPORTS if (e.module, e.function) == (self.module, self.function)]
        self._built: list[tuple[Export, Callable]] | None = None
        self._jit: Callable | None = None
        self.jit_calls = 0

    def jit(self) -> Callable:
        """The numba kernel (importing numba)."""
        if self._jit is None:
            self._jit = getattr(importlib.import_module(self.module, __package__), self.jit_function)
        return self._jit

    def built(self) -> list[tuple[Export, Callable]]:
        """The built variants (empty without a usable module)."""
        if self._built is None:
            mod = built_module()
            self._built = [(e, getattr(mod, e.name)) for e in self.exports] if mod is not None else []
        return self._built

    def __call__(self, *args: Any) -> Any:
        for export, fn in self.built():
            a = match(export.args, args)
            if a is not None:
                return fn(*a)
        if self.exports and self.built() and not self.jit_calls:
            log.info("compiled kernels: %s called with other types than exported (%s); numba compiles it",
                      self.function, ", ".join(_describe(x) for x in args))
        self.jit_calls += 1
        return self.jit()(*args)


def _describe(x: Any) -> str:
    if isinstance(x, np.ndarray):
        return f"{x.dtype}[{x.ndim}{'' if x.flags.c_contiguous else ', not C'}{'' if x.flags.writeable else ', ro'}]"
    if isinstance(x, tuple):
        return "(" + ", ".join(_describe(a) for a in x) + ")"
    return type(x).__name__


_KERNELS: dict[str, Kernel] = {}


def kernel(function: str, jit: str | None = None) -> Kernel:
    """The :class:`Kernel` for ``"module:function"`` and ``jit`` (one per pair, e.g.
    ``kernel(".wrapping.exits:exit_lines")``); a name of the form ``"module:function"``, or with ``jit`` as
    ``"module:function:jit"``, keys :data:`_KERNELS`."""
    key = function if jit is None else f"{function}:{jit}"
    if key not in _KERNELS:
        _KERNELS[key] = Kernel(function, jit)
    return _KERNELS[key]


def covers(function: str) -> bool:
    """Whether calls of ``"module:function"`` with the exported types run built code (no numba compile needed)."""
    module, _, name = function.partition(":")
    return built_module() is not None and any((e.module, e.function) == (module, name) for e in EXPORTS)


__all__ = ["EXPORTS", "Export", "Kernel", "kernel", "covers", "built_module", "match", "source_key", "machine_key",
           "numpy_major"]
