"""Which segments agree with the published moment-arm roles (T4_moment_arms.csv), as a table.

Evaluates every row of ``shoulder_drake/data/reference/T4_moment_arms.csv``
with :func:`shoulder_drake.wrapping.reference_checks.run_reference_checks`
(scapular-plane elevation 0-120 deg, axial rotation +-60 deg) and writes
``table_moment_arm_checks.csv`` and ``.md`` with the citation of each row.
"""

from __future__ import annotations

import csv

import shoulder_drake as sd
from _plotting import parser
from shoulder_drake.wrapping.reference_checks import run_reference_checks


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    checks = run_reference_checks(sd.load_anatomy())
    with open(args.out / "table_moment_arm_checks.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["ref_id", "source", "statement", "segments", "evaluation", "ours", "agrees"])
        for c in checks:
            w.writerow([c.ref_id, c.source, c.statement, " ".join(c.segments), c.evaluation, c.value, c.agrees])
    lines = ["| ref | source | statement | ours | agrees |", "|---|---|---|---|---|"]
    lines += [f"| {c.ref_id} | {c.source} | {c.statement} | {c.value} | {'yes' if c.agrees else '**no**'} |"
              for c in checks]
    (args.out / "table_moment_arm_checks.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"{sum(c.agrees for c in checks)}/{len(checks)} statements agree")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
