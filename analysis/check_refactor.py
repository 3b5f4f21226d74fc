"""Check that a refactor left the main job's numbers unchanged.

Runs the README's main job (``shoulder-drake elevation``, 0-80 deg in 10 deg
steps, all methods) -- or reads a CSV it wrote (``--csv``) -- and compares it
column by column, every column except ``time_*`` and the version, with the
CSV kept in ``tests/data/`` (first written at commit 222b331, before the
issue-10 refactor; rewritten by issue 13, whose force-stage changes moved
ASFE's and min-max-stress's numbers and added sum-activation3: see
``REFERENCE_NOTE``).  Numeric cells must agree to ``--rtol`` (default 1e-9,
i.e. to the printed digits); text cells exactly.  Columns added since
(e.g. the version and anatomy id) are reported, not compared.

When a later change moves the numbers on purpose (new anatomy, new
paths), regenerate the reference with ``--write-reference`` and name the
commit in ``REFERENCE`` below and in the test.
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The reference CSV and the commit that wrote it.
REFERENCE = ROOT / "tests" / "data" / "main_job_issue13.csv"
REFERENCE_COMMIT = "issue13"
#: Why the reference was last rewritten.
REFERENCE_NOTE = ("Issue 14 (session 16): a stability row's sweeps start from the row's seat under the compression "
                  "alone, with its Jacobian (TABLE_VERSION 7; the study's table 1075 -> 885 contact queries): the "
                  "sweeps converge to the same 0.1 % of C from another start, so stability limits move <= 2.2e-4, "
                  "forces <= 0.033 N, reactions <= 0.07 N, translations <= 0.0019 mm, contact areas <= 0.22 mm2, "
                  "peak pressures <= 0.004 MPa. "
                  "issue 12 (session 10): the one-joint model is the default -- warped scapula, articular obstacles, "
                  "the biceps sheath (BICL runs over the head and abducts): every force, reaction and translation "
                  "moves (ASFE reactions -10 to -25 % at 10-80 deg; README 'Results against the thesis'). "
                  "Issue 14 (session 9): the seat's line search retries a failing step on a fresh "
                  "finite-difference Jacobian before halving, and stops after two fresh steps that each gain < 1 % "
                  "(422 -> 340 contact evaluations): forces and reactions unchanged, translations move "
                  "<= 0.0007 mm, contact areas <= 0.14 mm2, peak pressures <= 0.002 MPa. "
                  "Issue 14 (session 8): the string solver compiled whole (REST_VERSION 4, rest routes re-solved): "
                  "one cell moved, ISP1 at 20 deg by 1e-4 N (the last printed digit); then the intermediate steps "
                  "of a continuation stopped at 10 um (WrapOptions.continuation_tol_m; the solved poses at the "
                  "solver's 2e-7 m): paths move ~1e-7 m, forces <= 0.01 N, reactions <= 0.04 N, translations "
                  "<= 6e-5 mm. "
                  "Issue 12 (session 7): the string solver judges the steps of a cycling segment by a merit "
                  "(rest routes re-solved, REST_VERSION 3): forces move <= 0.04 N, translations <= 0.0004 mm. "
                  "issue 14 (session 6): compiled distance-field and string-solver kernels (forces move <= 1e-4 N) "
                  "and equilibria warm-started from the nearest solved force, converged to 1e-4 of the load "
                  "(translations move <= 0.008 mm, to within 0.0003 mm of the exact equilibrium; they were up to "
                  "0.008 mm off it); sum-activation3 at 0 deg "
                  "solved by the KKT check of an SLSQP line-search stall. Issue 13 (session 6): min-max-stress's LP "
                  "solved exactly (HiGHS) and its ties broken within 1 % of the "
                  "maximum stress at every pose (it was 0.1 %, or 1 % where OSQP failed); only its 9 rows moved. "
                  "Session 5: ASFE's nearest-stable cuff supplement, soft minimum over thresholds and 3 mm role band, "
                  "on top of session 4's graded roles, stall rule, completion; sum-activation3 (54 rows: 6 methods x "
                  "9 poses). Written with drake 1.51.1, numpy 2.4.6, libigl 2.6.3, trimesh 5.2.5, after the "
                  "stability-ratio restart fix (TABLE_VERSION 5).")


def read_table(path: Path) -> list[dict[str, str]]:
    """Rows of an elevation CSV as dicts; a leading ``#`` parameter line (older format) is skipped."""
    with path.open(newline="", encoding="utf-8") as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def _num(s: str) -> float | None:
    try:
        return float(s)
    except ValueError:
        return None


#: Force statuses renamed since the reference was written (issue 16: one vocabulary for every
#: method, ``solved``; ASFE said ``converged``, the QPs ``optimal``).  Applied to the reference's
#: ``force_status`` cells only (of both tables), so a status that changed for any other reason
#: still differs.
RENAMED_FORCE_STATUS = {"converged": "solved", "optimal": "solved"}


def _renamed(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [dict(r, force_status=RENAMED_FORCE_STATUS.get(r["force_status"], r["force_status"]))
            if "force_status" in r else r for r in rows]


def compare(new: list[dict[str, str]], ref: list[dict[str, str]], rtol: float = 1e-9) -> list[str]:
    """Differences between two main-job tables (empty when they agree)."""
    new, ref = _renamed(new), _renamed(ref)
    problems: list[str] = []
    if len(new) != len(ref):
        return [f"{len(new)} rows, reference has {len(ref)}"]
    cols = [c for c in ref[0] if not c.startswith("time_") and c != "shoulder_drake_version"]
    missing = [c for c in cols if c not in new[0]]
    if missing:
        problems.append(f"columns missing: {missing}")
    for i, (a, b) in enumerate(zip(new, ref)):
        for c in cols:
            if c in missing:
                continue
            x, y = a[c], b[c]
            fx, fy = _num(x), _num(y)
            if fx is not None and fy is not None:
                same = (math.isnan(fx) and math.isnan(fy)) or math.isclose(fx, fy, rel_tol=rtol, abs_tol=1e-12)
            else:
                same = x == y
            if not same:
                problems.append(f"row {i} ({b.get('method')}, {b.get('elevation_deg')} deg) {c}: {x} != {y}")
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--csv", type=Path, help="an elevation.csv to check (default: run the main job now)")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--write-reference", action="store_true", help="overwrite the reference with this run")
    args = ap.parse_args(argv)
    csv_path = args.csv
    if csv_path is None:
        out = Path(tempfile.mkdtemp(prefix="check_refactor_"))
        subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "elevation", "--out", str(out), "--quiet"],
                       check=True)
        csv_path = out / "elevation.csv"
    new = read_table(csv_path)
    if args.write_reference:
        REFERENCE.write_bytes(csv_path.read_bytes())
        print(f"wrote {REFERENCE}")
        return 0
    problems = compare(new, read_table(REFERENCE), args.rtol)
    extra = [c for c in new[0] if c not in read_table(REFERENCE)[0]] if new else []
    if extra:
        print(f"new columns (not compared): {extra}")
    for p in problems[:50]:
        print(p)
    print(f"{len(new)} rows checked against {REFERENCE.name} (commit {REFERENCE_COMMIT}): "
          f"{'identical' if not problems else f'{len(problems)} differences'}")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
