"""The main job's numbers are unchanged by refactors (issue 10).

Runs the README's main job (``shoulder-drake elevation``) and compares its
CSV, every column except ``time_*`` and the version, with
``tests/data/main_job_issue13.csv`` via ``analysis/check_refactor.py`` (first
written at 222b331 before the issue-10 refactor, rewritten by issue 13's
force-stage changes; its sum-force2 / sum-stress2 / sum-activation2 rows are
checked against the 222b331 table too, which those changes did not touch, to
physical tolerances since the stability-ratio fix and new library versions
moved them slightly).  When a change moves the numbers on purpose
(new anatomy or paths), regenerate the reference
(``python analysis/check_refactor.py --write-reference``) and name the new
commit here and in ``check_refactor.REFERENCE_COMMIT``.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _checker():
    spec = importlib.util.spec_from_file_location("check_refactor", ROOT / "analysis" / "check_refactor.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_main_job_matches_the_pre_refactor_csv(tmp_path):
    chk = _checker()
    assert chk.REFERENCE_COMMIT == "issue13" and chk.REFERENCE.name == "main_job_issue13.csv"
    out = tmp_path / "D"
    subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "elevation", "--out", str(out), "--quiet"],
                   check=True, timeout=900)
    new, ref = chk.read_table(out / "elevation.csv"), chk.read_table(chk.REFERENCE)
    assert len(new) == len(ref) == 9 * 6
    assert chk.compare(new, ref) == []
    # The QPs issue 13 left alone are still the pre-refactor numbers, to within what the stability-ratio
    # restart fix (TABLE_VERSION 5) and the library versions of a fresh install move (measured 2026-12-21:
    # forces <= 2.2 N and 0.9 %, reactions <= 1.4 %, translations <= 0.05 mm): a physical, not a bitwise, check.
    old = chk.read_table(ROOT / "tests" / "data" / "main_job_222b331.csv")
    keep = ("sum-force2", "sum-stress2", "sum-activation2")
    for r, q in zip([r for r in new if r["method"] in keep], [r for r in old if r["method"] in keep]):
        for k in q:
            if k.startswith("force_") and k != "force_status":
                assert abs(float(r[k]) - float(q[k])) <= max(3.0, 0.015 * float(q[k])), (r["method"], k)
            elif k.startswith("translation_"):
                assert abs(float(r[k]) - float(q[k])) <= 0.08, (r["method"], k)
            elif k == "joint_reaction_N":
                assert float(r[k]) == pytest.approx(float(q[k]), rel=0.02), r["method"]


def test_the_comparison_can_fail():
    chk = _checker()
    ref = chk.read_table(chk.REFERENCE)
    moved = [dict(r) for r in ref]
    moved[7]["joint_reaction_N"] = str(float(moved[7]["joint_reaction_N"]) * (1 + 1e-6))
    problems = chk.compare(moved, ref)
    assert len(problems) == 1 and "joint_reaction_N" in problems[0]
    # The renamed force statuses are mapped (issue 16), any other status change is caught.
    renamed = [dict(r, force_status="solved") for r in ref]
    assert chk.compare(renamed, ref) == []
    wrong = [dict(r, force_status="not_converged") if i == 3 else r for i, r in enumerate(renamed)]
    assert len(chk.compare(wrong, ref)) == 1
    # Timings are not compared.
    moved = [dict(r, time_forces_s="9") for r in ref]
    assert chk.compare(moved, ref) == []


def test_no_package_module_is_over_450_lines():
    """Issue 10: modules split by concern; keep them that way."""
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / "shoulder_drake").rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 450}
    assert not long, long


def test_stage_modules_import_as_modules():
    import importlib
    import types

    for name in ("shoulder_drake.forces.asfe", "shoulder_drake.studies.elevation"):
        parent, _, child = name.rpartition(".")
        assert isinstance(getattr(importlib.import_module(parent), child), types.ModuleType), name
