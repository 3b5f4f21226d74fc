"""The main job's numbers are unchanged by refactors (issue 10).

Runs the README's main job (``shoulder-drake elevation``) and compares its
CSV, every column except ``time_*`` and the version, with
``tests/data/main_job_issue13.csv`` via ``analysis/check_refactor.py`` (first
written at 222b331 before the issue-10 refactor, rewritten by issue 13's
force-stage changes and by later sessions, each named in
``check_refactor.REFERENCE_NOTE``).  Until session 10 the sum-force2 /
sum-stress2 / sum-activation2 rows were also held to the 222b331 table at
physical tolerances; the one-joint paths of issue 12 moved every number on
purpose, so that check ended there.  When a change moves the numbers on purpose
(new anatomy or paths), regenerate the reference
(``python analysis/check_refactor.py --write-reference``) and name the new
commit here and in ``check_refactor.REFERENCE_COMMIT``.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path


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
