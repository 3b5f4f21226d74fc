"""ASFE's convergence over the grid of issue 13: the thesis's six worked cases and the single-muscle what-ifs.

Grid (scapular-plane elevation 0-90 deg in 10 deg steps, the contact
model's stability limits enforced as in the main job):

* the six worked cases (+-elevation, +-plane of elevation: 15 N at 0.6 m
  perpendicular to the humerus; +-axial: a pure 9 N m torque) at every pose;
* each of the 12 muscles disabled alone x hand load 0 / 10 / 20 / 40 N
  (plus the arm's weight) at every pose.

Writes into ``--out`` (default ``analysis/figures/asfe_convergence``):
``asfe_convergence.csv`` (one row per case: force status, stable, joint
reaction, stability ratio and limit, cuff supplement, completion share and,
where the solution is balanced but unstable, whether any stable balanced
set exists: sum-activation2 under the same limits) and
``asfe_convergence_summary.json`` (counts per status, per part of the
grid); prints the counts.  ``--methods`` adds other methods for comparison.
The force problems are the main job's (same paths, socket and limits); no
equilibrium is solved (the question is the force stage's).
"""

from __future__ import annotations

import csv
import math
from collections import Counter

import numpy as np

import shoulder_drake as sd
from _plotting import parser
from shoulder_drake._json import dumps
from shoulder_drake._log import Bar
from shoulder_drake.contact.plant import build_plant
from shoulder_drake.contact.stability import stability_table
from shoulder_drake.forces import ForceProblem, arm_weight, solve_forces
from shoulder_drake.forces.cases import THESIS_CASES, worked_case_load
from shoulder_drake.studies import elevation as E

HAND_LOADS_N = (0.0, 10.0, 20.0, 40.0)


def main(argv=None) -> int:
    from pathlib import Path

    ap = parser(__doc__)
    ap.set_defaults(out=None)
    ap.add_argument("--methods", default="asfe", help="comma-separated force methods (default asfe)")
    ap.add_argument("--step-deg", type=float, default=10.0, metavar="DEG", help="pose step (default 10)")
    args = ap.parse_args(argv)
    out = args.out or Path("analysis/figures/asfe_convergence")
    out.mkdir(parents=True, exist_ok=True)
    methods = tuple(m for m in args.methods.split(",") if m)
    a = sd.load_anatomy()
    el = np.radians(np.arange(0.0, 90.0 + 1e-9, args.step_deg))
    muscles = sorted({m.muscle for m in a.muscles})
    poses = [sd.Pose(0.0, float(e), 0.0) for e in el]
    # The main job's stability limits (its table, every compression row, x its margin), built once.
    cp = build_plant(a, sd.ArticularParameters())
    socket = cp.socket_glenoid
    comps = list(E.STABILITY_COMPRESSIONS_N) + list(E.EXTENSION_COMPRESSIONS_N)
    table = stability_table(cp, comps, frame=(socket.normal, socket.superior, socket.anterior))
    crit = E._criterion(comps, table, E.DEFAULT_STABILITY_MARGIN)
    paths = sd.wrap_many(a, poses)
    cases = [("worked cases", name, "", 0.0, (lambda pose, name=name: worked_case_load(name, pose)))
             for name in THESIS_CASES]
    cases += [("what-ifs", "arm weight", muscle, h, (lambda pose, h=h: arm_weight(pose, hand_load_N=h)))
              for muscle in muscles for h in HAND_LOADS_N]
    cols = ["part", "case", "disabled", "hand_load_N", "method", "elevation_deg", "force_status", "stable",
            "joint_reaction_N", "stability_ratio", "stability_limit", "rc_supplement_fraction",
            "completion_fraction", "stable_solution_exists", "stop_reason"]
    counts: dict = {}
    bar = Bar(total=len(cases) * len(poses) * len(methods), desc="grid")
    with open(out / "asfe_convergence.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for part, case, dis, h, load_at in cases:
            for pose, pp in zip(poses, paths):
                prob = ForceProblem.from_paths(a, pp, load_at(pose), disable=dis, glenoid=socket)
                for m in methods:
                    s = solve_forces(prob, m, crit)
                    bar.advance()
                    # Where the method ends balanced but unstable: does any stable balanced set exist?
                    # (sum-activation2 under the same limits; its infeasibility is OSQP's certificate.)
                    exists = ""
                    if s.status == "solved" and not s.stable:
                        exists = str(solve_forces(prob, "sum-activation2", crit).stable)
                    w.writerow([part, case, dis, f"{h:g}", m, f"{math.degrees(pose.elevation):g}", s.status,
                                s.stable, f"{s.joint_reaction_N:.1f}", f"{s.stability_ratio:.4f}",
                                f"{s.stability_limit:.4f}", f"{s.rotator_cuff_supplement_fraction:.4f}",
                                f"{s.detail('completion_fraction', 0.0):.4f}", exists, s.detail("stop_reason", "")])
                    c = counts.setdefault((part, m), Counter())
                    c[s.status] += 1
                    c["stable" if s.stable else ("unstable" if s.status == "solved" else "-")] += 1
                    c["completed"] += s.detail("completion_fraction", 0.0) > 0
                    if exists:
                        c["unstable, a stable set exists" if exists == "True" else "unstable, no stable set"] += 1
    bar.close()
    summary = {"grid": {"elevations_deg": [float(math.degrees(e)) for e in el], "worked_cases": list(THESIS_CASES),
                        "disabled_one_at_a_time": muscles, "hand_loads_N": list(HAND_LOADS_N)},
               "stability": "ratio (the contact model's limits x 0.95, as the main job)", "version": sd.__version__,
               "counts": {f"{p} / {m}": dict(c) for (p, m), c in counts.items()}}
    (out / "asfe_convergence_summary.json").write_text(dumps(summary) + "\n")
    for k, v in summary["counts"].items():
        print(k, v)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
