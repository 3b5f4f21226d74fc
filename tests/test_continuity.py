"""Jumps between neighbouring poses and their named causes (issue 13), on small synthetic studies."""

from __future__ import annotations

import numpy as np

from shoulder_drake.studies.continuity import REAL_CAUSES, find_jumps
from shoulder_drake.studies.results import ElevationStudy, StudyRow

FMAX = (100.0, 100.0)


class _Sol:
    def __init__(self, **d):
        self._d = d

    def detail(self, key, default=None):
        return self._d.get(key, default)


def _row(method, k, forces, R, *, supplement=0.0, ratio=0.1, limit=0.5):
    return StudyRow(method=method, elevation_rad=np.radians(2.0 * k), force_status="solved", forces_N=tuple(forces),
                    joint_reaction_N=R, body_weight_N=700.0, compression_N=R, shear_N=0.0, superior_shear_N=0.0,
                    anterior_shear_N=0.0, stability_ratio=ratio, stability_limit=limit, stable=True,
                    rc_supplement_fraction=supplement, equilibrium_status="converged", translation_superior_m=0.0,
                    translation_anterior_m=0.0, translation_lateral_m=0.0, contact_area_m2=1e-4,
                    peak_pressure_Pa=1e6, time_forces_s=0.0, time_equilibrium_s=0.0)


def _study(rows, M=None, sols=None):
    P = len({r.elevation_rad for r in rows})
    M = np.zeros((P, 2, 3)) if M is None else M
    sols = sols or [_Sol(threshold=1.0, completion_fraction=0.0)] * len(rows)
    return ElevationStudy(ids=("A", "B"), rows=tuple(rows), moment_arms_m=M, fmax_N=FMAX, solutions=tuple(sols))


def test_smooth_study_has_no_jumps():
    rows = [_row("sum-stress2", k, (10.0 + k, 20.0), 100.0 + 5 * k) for k in range(5)]
    assert find_jumps(_study(rows)) == ()


def test_a_route_change_explains_a_jump():
    rows = [_row("sum-stress2", k, f, R) for k, (f, R) in enumerate([((10, 20), 100), ((11, 20), 102),
                                                                      ((40, 20), 160)])]
    M = np.zeros((3, 2, 3))
    M[2, 0, 0] = 0.006  # segment A's moment arm moves 6 mm between poses 1 and 2
    (j,) = find_jumps(_study(rows, M))
    assert j.segment == "A" and j.reaction_jump and j.causes == ("route change",) and j.explained
    assert abs(j.segment_change_fraction - 0.29) < 1e-12


def test_saturation_and_the_stability_limit_are_named():
    rows = [_row("sum-stress2", 0, (60, 20), 300, ratio=0.2), _row("sum-stress2", 1, (100, 20), 420, ratio=0.5)]
    (j,) = find_jumps(_study(rows))
    assert set(j.causes) == {"saturation", "stability limit"} and set(j.causes) <= set(REAL_CAUSES)


def test_algorithmic_causes_do_not_count_as_real():
    rows = [_row("asfe", 0, (10, 20), 100), _row("asfe", 1, (40, 20), 100)]
    sols = [_Sol(threshold=0.8, completion_fraction=0.0), _Sol(threshold=1.2, completion_fraction=0.03)]
    (j,) = find_jumps(_study(rows, sols=sols))
    assert j.causes == ("asfe threshold switch", "asfe completion") and not j.explained
    rows = [_row("sum-force2", 0, (10, 20), 100), _row("sum-force2", 1, (40, 20), 100)]
    (j,) = find_jumps(_study(rows))
    assert j.causes == ("unexplained",) and not j.explained


def test_limits_are_the_issue_rule():
    # 15 % of the larger reaction, or 40 N for the nearly unloaded arm; 10 % of Fmax per segment.
    base = [_row("sum-force2", 0, (10, 20), 30.0), _row("sum-force2", 1, (19.9, 20), 69.0)]
    assert find_jumps(_study(base)) == ()
    over = [_row("sum-force2", 0, (10, 20), 30.0), _row("sum-force2", 1, (20.1, 20), 71.0)]
    (j,) = find_jumps(_study(over))
    assert j.reaction_jump
