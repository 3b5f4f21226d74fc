"""Kernels compiled at install (shoulder_drake._aot, _aot_build): used when they match, numba otherwise, same bits."""

from __future__ import annotations

import os
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest

from shoulder_drake import _aot

#: .ci/run sets SHOULDER_DRAKE_REQUIRE_AOT=1: there a module that was not built fails these tests instead of skipping.
needs_built = pytest.mark.skipif(_aot.built_module() is None and os.environ.get("SHOULDER_DRAKE_REQUIRE_AOT") != "1",
                                 reason="the install-time kernels are not built here")


def test_match_takes_exactly_the_exported_types():
    spec = ("f8:2w", "i8:1", "f8", "i8", "b1", "f8:3*2")
    X, idx, c = np.zeros((4, 3)), np.arange(4), np.zeros((2, 2, 2))
    ok = (X, idx, 1, np.int64(3), np.bool_(True), (c, c))
    got = _aot.match(spec, ok)
    assert got is not None and type(got[2]) is float and type(got[3]) is int and got[4] is True
    bad = {
        "float32 array": (X.astype(np.float32),) + ok[1:],
        "not C-contiguous": (np.asfortranarray(np.zeros((4, 3))),) + ok[1:],
        "a column view": (np.zeros((4, 6))[:, ::2],) + ok[1:],
        "wrong ndim": (X.ravel(),) + ok[1:],
        "int32 indices": (X, idx.astype(np.int32)) + ok[2:],
        "bool for a float": ok[:2] + (True,) + ok[3:],
        "float for an int": ok[:3] + (3.0,) + ok[4:],
        "int for a bool": ok[:4] + (1,) + ok[5:],
        "tuple of 3": ok[:5] + ((c, c, c),),
        "list for a tuple": ok[:5] + ([c, c],),
        "too few": ok[:5],
    }
    for why, args in bad.items():
        assert _aot.match(spec, args) is None, why
    ro = X.copy()
    ro.flags.writeable = False
    assert _aot.match(spec, (ro,) + ok[1:]) is None  # the kernel writes into it
    assert _aot.match(("f8:2",), (ro,)) is not None  # read only is fine where it only reads


def test_scalars_the_built_code_cannot_take_exactly_go_to_numba():
    assert _aot.match(("f8",), (np.longdouble(1.0),)) is None  # float() would round it
    assert _aot.match(("f8",), (np.float32(0.5),)) == (0.5,)
    assert _aot.match(("f8",), (10 ** 400,)) is None  # too large for a float
    assert _aot.match(("i8",), (2 ** 63,)) is None and _aot.match(("i8",), (-(2 ** 63),)) == (-(2 ** 63),)
    assert _aot.match(("i8",), (np.uint64(2 ** 64 - 1),)) is None


class _Module:
    def __init__(self, source, numpy, machine):
        self.source_key, self.numpy_major, self.machine_key = (lambda: source), (lambda: numpy), (lambda: machine)


def test_a_module_for_another_numpy_or_cpu_is_not_used():
    """numpy 1 and 2 differ in their C layout (a numpy 2 build gave wrong answers under numpy 1.26), and a
    host-CPU build may crash elsewhere: both are refused, with the reason; a generic build (0) fits anywhere."""
    key, npm, here = _aot.source_key(), _aot.numpy_major(), _aot.machine_key()
    assert _aot._stale(_Module(key, npm, 0)) == "" and _aot._stale(_Module(key, npm, here)) == ""
    assert "numpy" in _aot._stale(_Module(key, npm + 1, 0))
    assert "CPU" in _aot._stale(_Module(key, npm, here ^ 1))
    assert "sources" in _aot._stale(_Module(key ^ 1, npm, 0))
    assert "does not say" in _aot._stale(object())
    other = subprocess.run([sys.executable, "-c", "from shoulder_drake import _aot; print(_aot.machine_key())"],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 0, other.stderr
    assert here is not None and here > 0 and int(other.stdout.split()[-1]) == here  # the same in a new process


_ROOT = Path(_aot.__file__).parent


def _package_imports(rel: str, tree) -> list[tuple[str, tuple[str, ...]]]:
    """(module file relative to the package, names imported from it) for every import of the package in a
    file, relative or absolute (``from .x import a``, ``from shoulder_drake.x import a``, ``import
    shoulder_drake.x``)."""
    import ast

    package = ("shoulder_drake",) + Path(rel).parent.parts
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, ()) for a in node.names if a.name.split(".")[0] == "shoulder_drake"]
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else ()
            mod = ".".join(base + tuple(filter(None, (node.module or "").split("."))))
            if mod.split(".")[0] != "shoulder_drake":
                continue
            if (_ROOT.joinpath(*mod.split(".")[1:]) / "__init__.py").exists():  # from a package: its modules
                out += [(f"{mod}.{a.name}", ()) for a in node.names]
            else:
                out.append((mod, tuple(a.name for a in node.names)))
    return [("/".join(m.split(".")[1:]) + ".py", names) for m, names in out]


def test_the_kernels_import_nothing_of_the_package_outside_their_sources():
    """numba freezes the globals a kernel reads at compile time: a constant imported from a module that is not in
    SOURCES could change without the key noticing, and the stale module would be used."""
    import ast

    root = Path(_aot.__file__).parent
    # Python-level helpers only (not compiled code), by module and, where the module has more, by name.
    harmless = {"_cache.py": None, "_log.py": None, "_repr.py": None, "_checks.py": None, "errors.py": None,
                "_aot.py": None,  # EXPORTS (in the key by its repr), the type tokens
                "forces/asfe.py": {"ASFEParameters"}}  # the warm-up's default parameters, passed as arguments
    for rel in _aot.SOURCES:
        for path, names in _package_imports(rel, ast.parse((root / rel).read_text())):
            if path in _aot.SOURCES:
                continue
            assert path in harmless, (rel, path)
            allowed = harmless[path]
            assert allowed is None or set(names) <= allowed, (rel, path, names)


def test_the_import_check_sees_every_form():
    import ast

    src = ("from .x import a\nfrom ..y import b\nfrom shoulder_drake.z import c\nimport shoulder_drake.w.v\n"
           "from . import u\nfrom shoulder_drake import _aot\nimport numpy\nfrom numba import njit\n")
    got = _package_imports("wrapping/k.py", ast.parse(src))
    assert got == [("wrapping/x.py", ("a",)), ("y.py", ("b",)), ("z.py", ("c",)), ("w/v.py", ()),
                   ("wrapping/u.py", ()), ("_aot.py", ())]


def test_covers_leaves_each_callers_numba_function():
    """``covers`` answers without making a Kernel, and a kernel asked for with ``jit=`` keeps it."""
    k = _aot.kernel(".forces._asfe_kernel:run_one", jit="run_one_checked")
    _aot.covers(".forces._asfe_kernel:run_one")
    assert _aot.kernel(".forces._asfe_kernel:run_one", jit="run_one_checked") is k
    assert k.jit_function == "run_one_checked"
    assert _aot.kernel(".forces._asfe_kernel:run_one").jit_function == "run_one"


def test_every_export_names_a_numba_kernel_and_a_known_type():
    import importlib

    tokens = {"f8", "i8", "b1"}
    for e in _aot.EXPORTS:
        assert hasattr(importlib.import_module(e.module, "shoulder_drake"), e.function), e
        for t in e.args + e.returns:
            base = t.partition("*")[0]
            assert base.partition(":")[0] in tokens and (":" not in base or base.split(":")[1].rstrip("w").isdigit())


def test_source_key_follows_the_kernel_sources(tmp_path):
    import shutil
    from pathlib import Path

    root = Path(_aot.__file__).parent
    for rel in _aot.SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(root / rel, tmp_path / rel)
    assert _aot.source_key(tmp_path) == _aot.source_key()
    with open(tmp_path / "wrapping" / "solver.py", "a") as fh:  # a frozen constant's module
        fh.write("\n")
    assert _aot.source_key(tmp_path) != _aot.source_key()


@needs_built
def test_a_module_built_from_other_sources_is_not_used(monkeypatch):
    monkeypatch.setattr(_aot, "_MODULE_STATE", {})
    monkeypatch.setattr(_aot, "_KERNELS", {})
    monkeypatch.setattr(_aot, "source_key", lambda root=None: 12345)
    assert _aot.built_module() is None and not _aot.covers(".wrapping.exits:span_ends")


def test_switched_off_by_the_environment(jit_only):
    assert _aot.built_module() is None and not _aot.covers(".wrapping._solve_kernel:solve_loop")


@needs_built
def test_built_module_is_there_where_the_install_built_it():
    """CI installs with the build step: a failed compile there must fail here, not silently run numba."""
    assert _aot.built_module() is not None
    assert all(_aot.covers(f"{e.module}:{e.function}") for e in _aot.EXPORTS)


@needs_built
def test_other_argument_types_go_to_numba_with_the_same_result(anatomy):
    """A Fortran-ordered array is not the exported type: numba takes that call (the built code would read it
    wrongly), and the answer is the same."""
    k = _aot.kernel(".wrapping._field_kernel:evaluate_field")
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.03, 0.03, (50, 3))
    from shoulder_drake.wrapping import Wrapper, WrapOptions

    f = Wrapper(anatomy, WrapOptions()).fields[0]
    before = k.jit_calls
    phi_c, grad_c = k(f.coeffs, f.origin, float(f.spacing), f.outside_phi, np.ascontiguousarray(pts))
    assert k.jit_calls == before
    phi_f, grad_f = k(f.coeffs, f.origin, float(f.spacing), f.outside_phi, np.asfortranarray(pts))
    assert k.jit_calls == before + 1
    assert np.array_equal(phi_c, phi_f) and np.array_equal(grad_c, grad_f)


def _wrap_and_solve(anatomy, paths):
    """Nodes and moment arms at two poses from cold starts, and ASFE's forces on ``paths``."""
    from shoulder_drake.anatomy.frames import Pose
    from shoulder_drake.forces import ForceProblem, RatioCriterion, arm_weight, solve_asfe
    from shoulder_drake.wrapping import Wrapper, WrapOptions

    w = Wrapper(anatomy, WrapOptions())
    idx = list(range(len(w.ids)))
    out = []
    for pose in (Pose(0.0, np.radians(30.0), 0.0), Pose(0.0, np.radians(60.0), np.radians(-30.0))):
        solved, iters = w.continuation(idx, pose.R_JH)
        out.append(solved[3].nodes.copy())
        out.append(np.array([p.moment_arms_m for p in w.assemble(idx, pose, pose.R_JH, solved, iters)]))
    sol = solve_asfe(ForceProblem.from_paths(anatomy, paths, arm_weight(paths.pose)), RatioCriterion())
    return out + [np.asarray(sol.forces_N)]


@needs_built
def test_built_kernels_give_numbas_results_to_the_bit(anatomy, scaption_sweep, monkeypatch):
    """Same functions, same compiler, same CPU: the built string solver, exit lines and ASFE agree with
    numba's exactly (nodes and moment arms at two poses from cold starts, ASFE's forces)."""
    before = {n: k.jit_calls for n, k in _aot._KERNELS.items()}
    built = _wrap_and_solve(anatomy, scaption_sweep[2])
    assert all(k.jit_calls == before.get(n, 0) for n, k in _aot._KERNELS.items())
    monkeypatch.setenv(_aot.ENV, "0")
    monkeypatch.setattr(_aot, "_MODULE_STATE", {})
    monkeypatch.setattr(_aot, "_KERNELS", {})
    jit = _wrap_and_solve(anatomy, scaption_sweep[2])
    assert any(k.jit_calls for k in _aot._KERNELS.values())
    assert len(built) == len(jit) == 5
    for b, j in zip(built, jit):
        assert np.array_equal(b, j)


_MAIN_PATH = """
import sys, numpy as np, shoulder_drake as sd
from shoulder_drake import _aot
an = sd.load_anatomy()
sweep = sd.wrap_many(an, [sd.Pose(0.0, np.radians(e), 0.0) for e in (10.0, 50.0)], processes=1, progress=False)
from shoulder_drake.forces import ForceProblem, RatioCriterion, arm_weight, solve_asfe
solve_asfe(ForceProblem.from_paths(an, sweep[1], arm_weight(sweep[1].pose)), RatioCriterion())
print({k: v.jit_calls for k, v in _aot._KERNELS.items()}, "numba" in sys.modules)
"""


@needs_built
def test_the_main_path_runs_built_code_only():
    """A wrap and an ASFE solve in a new process call every kernel with its exported types (no numba
    compile) and never import numba."""
    r = subprocess.run([sys.executable, "-c", _MAIN_PATH], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    calls, numba = r.stdout.strip().splitlines()[-1].rsplit(" ", 1)
    counts = eval(calls)  # noqa: S307 - our own printout
    assert set(counts) >= {".wrapping._solve_kernel:solve_loop", ".wrapping.exits:exit_lines",
                           ".forces._asfe_kernel:run_one:run_one_checked"}
    assert all(v == 0 for v in counts.values()), counts
    assert numba == "False"
