"""Build :mod:`shoulder_drake._aot_kernels`: the kernels of :data:`shoulder_drake._aot.EXPORTS`, compiled ahead of time.

Run by the install (the build hook ``hatch_build.py``) and by hand after a
kernel changes::

    python -m shoulder_drake._aot_build            # into the package folder
    python shoulder_drake/_aot_build.py --out DIR  # the same, without importing the package

numba's ``pycc`` compiles each kernel's Python function for its exported
types, for a CPU (``--cpu`` or ``SHOULDER_DRAKE_AOT_CPU``: ``generic`` by
default, which runs on every machine of the platform and measured as fast
and bit-identical here; ``host`` for this machine's CPU only), into a
temporary folder; the module then replaces the old one atomically.  The
module also exports what it was built from: ``source_key()`` (the hash of the
sources, :func:`shoulder_drake._aot.source_key`), ``numpy_major()`` and
``machine_key()`` (0 unless built for ``host``), so that a module that does
not fit is never used.  Only numba and numpy are needed: the package's own ``__init__``
files (which import Drake, scipy, trimesh) are bypassed, so this also runs in
pip's isolated build environment.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import shutil
import sys
import tempfile
import time
import types
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def _bare_package() -> None:
    """Import this package's modules without running its ``__init__`` files (nor those of its subpackages)."""
    if "shoulder_drake" in sys.modules and getattr(sys.modules["shoulder_drake"], "__file__", None):
        return  # the real package is already imported
    for name, folder in (("shoulder_drake", _HERE), ("shoulder_drake.wrapping", _HERE / "wrapping"),
                         ("shoulder_drake.anatomy", _HERE / "anatomy"), ("shoulder_drake.forces", _HERE / "forces")):
        pkg = types.ModuleType(name)
        pkg.__path__ = [str(folder)]
        sys.modules[name] = pkg


def _numba_type(token: str):
    from numba.core import types as nt

    scalars = {"f8": nt.float64, "i8": nt.int64, "b1": nt.boolean}
    if ":" not in token:
        return scalars[token]
    item, _, n = token.partition("*")
    dt, _, nd = item.partition(":")
    array = nt.Array(scalars[dt], int(nd.rstrip("w")), "C")
    return nt.UniTuple(array, int(n)) if n else array


def built_key(path: Path) -> tuple[int, int, int] | None:
    """``(source_key(), numpy_major(), machine_key())`` of the module file at ``path``, or None if it does not
    load."""
    try:
        spec = importlib.util.spec_from_file_location("shoulder_drake._aot_kernels", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return int(mod.source_key()), int(mod.numpy_major()), int(mod.machine_key())
    except Exception:  # noqa: BLE001 - any failure means "rebuild"
        return None


def build(out: Path = _HERE, cpu: str | None = None, force: bool = False, verbose: bool = True) -> Path:
    """Compile the exported kernels into ``out``/``_aot_kernels<ext>``; returns its path.

    Parameters
    ----------
    out : Path
        Folder of the module (the package folder for the package to find it).
    cpu : str, optional
        LLVM CPU name; default ``$SHOULDER_DRAKE_AOT_CPU`` or ``generic``.  Any other (``host``, ``skylake``, ...)
        records this machine's CPU (:func:`shoulder_drake._aot.machine_key`), and the module is used only on it.
    force : bool
        Rebuild even if the module there was built from these sources, numpy and CPU.
    """
    # One scratch folder, removed after: the package's caches while its modules are imported here (unless set),
    # and the temporary folder of numba's pycc, which leaves its C file and object behind.
    scratch, before = Path(tempfile.mkdtemp(prefix="shoulder_drake_build_")), tempfile.tempdir
    unset = [var for var in ("SHOULDER_DRAKE_CACHE", "NUMBA_CACHE_DIR") if var not in os.environ]
    for var in unset:
        os.environ[var] = str(scratch / var.lower())
    (scratch / "tmp").mkdir()
    tempfile.tempdir = str(scratch / "tmp")
    try:
        return _build(Path(out), cpu or os.environ.get("SHOULDER_DRAKE_AOT_CPU", "generic"), force, verbose)
    finally:
        tempfile.tempdir = before
        for var in unset:
            os.environ.pop(var, None)
        shutil.rmtree(scratch, ignore_errors=True)


def _build(out: Path, cpu: str, force: bool, verbose: bool) -> Path:
    _bare_package()
    import warnings

    from shoulder_drake import _aot

    with warnings.catch_warnings():  # pycc is "pending deprecation" in numba; it is what compiles ahead of time
        warnings.simplefilter("ignore")
        from numba.core import types as nt
        from numba.pycc import CC

    import sysconfig

    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{_aot.MODULE}{sysconfig.get_config_var('EXT_SUFFIX')}"
    machine = 0 if cpu == "generic" else _aot.machine_key()  # any named CPU's code runs only on a CPU like it
    if machine is None:
        raise RuntimeError(f"cannot tell this machine's CPU, so a module built for cpu {cpu!r} could not be kept "
                           "from running on another one: build for 'generic'")
    key = (_aot.source_key(), _aot.numpy_major(), machine)
    if not force and target.exists() and built_key(target) == key:
        if verbose:
            print(f"{target} is built from these sources, numpy and CPU; nothing to do")
        return target
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix=".aot_", dir=out))
    try:
        cc = CC(_aot.MODULE)
        cc.output_dir = str(tmp)
        cc.target_cpu = cpu
        cc.verbose = False
        for e in _aot.EXPORTS:
            fn = getattr(importlib.import_module(e.module, "shoulder_drake"), e.function)
            ret = nt.Tuple(tuple(_numba_type(t) for t in e.returns))
            cc.export(e.name, ret(*(_numba_type(t) for t in e.args)))(getattr(fn, "py_func", fn))
        for name, value in zip(("source_key", "numpy_major", "machine_key"), key):
            namespace: dict = {}
            exec(f"def {name}():\n    return {value}\n", namespace)
            cc.export(name, nt.int64())(namespace[name])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        made = tmp / target.name
        if built_key(made) != key:
            raise RuntimeError(f"the module built in {tmp} does not load or carries the wrong key")
        os.replace(made, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if verbose:
        print(f"built {target} ({len(_aot.EXPORTS)} kernels, cpu {cc.target_cpu}) in {time.perf_counter() - t0:.1f} s")
    return target


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m shoulder_drake._aot_build", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=_HERE, help="folder of the module (default: the package folder)")
    ap.add_argument("--cpu", default=None, help="LLVM CPU name (default generic; host: this machine only)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    a = ap.parse_args(argv)
    build(a.out, a.cpu, a.force)
    return 0


if __name__ == "__main__":
    if __package__ in (None, ""):  # run as a file: this package's modules by their full names, not bare
        sys.path[:] = [str(_HERE.parent)] + [p for p in sys.path if Path(p or ".").resolve() != _HERE]
    raise SystemExit(main())
