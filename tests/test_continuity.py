"""Jumps between neighbouring poses and their named causes (issue 13), on small synthetic studies."""

from __future__ import annotations

import numpy as np

from shoulder_drake.studies.continuity import CONTINUOUS, REAL_CAUSES, REFINED_SHARE_MAX, find_jumps, refine_jumps
from shoulder_drake.studies.results import ElevationStudy, StudyRow

FMAX = (100.0, 100.0)


class _Sol:
    def __init__(self, **d):
        self._d = d

    def detail(self, key, default=None):
        return self._d.get(key, default)


def _row(method, k, forces, R, *, supplement=0.0, ratio=0.1, limit=0.5, elevation_deg=None):
    e = 2.0 * k if elevation_deg is None else elevation_deg
    return StudyRow(method=method, elevation_rad=np.radians(e), force_status="solved", forces_N=tuple(forces),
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


class _Paths:
    """Just what the continuity check reads of a pose's MusclePaths."""

    def __init__(self, events):
        self.ids, self._e = ("A", "B"), events

    def __getitem__(self, i):
        return type("P", (), {"route_event": self._e.get(i, "")})()


def _resampler(profile, calls, route_at_deg=None):
    """resample(methods, elevations) from profile(e_deg) -> (forces, R); records the elevations asked for."""
    def resample(methods, el):
        calls.append(np.degrees(el))
        rows = [_row(m, 0, *profile(np.degrees(e)), elevation_deg=np.degrees(e)) for m in methods for e in el]
        paths = ()
        if route_at_deg is not None:  # the wrapper's flag sits on the first pose past the switch
            past = [e for e in np.degrees(el) if e > route_at_deg]
            paths = tuple(_Paths({"A": "route_change"} if past and e == min(past) else {}) for e in np.degrees(el))
        return ElevationStudy(ids=("A", "B"), rows=tuple(rows), moment_arms_m=np.zeros((len(el), 2, 3)),
                              fmax_N=FMAX, solutions=(), paths=paths)
    return resample


def _coarse(profile):
    rows = [_row("sum-force2", 0, *profile(e), elevation_deg=e) for e in (2.0, 4.0)]
    (j,) = find_jumps(_study(rows))
    assert j.causes == ("unexplained",)
    return j


def test_a_steep_slope_is_continuous_when_refined():
    def ramp(e):  # 15 N per degree: 30 % of Fmax over the 2 deg step
        return (10.0 + 15.0 * (e - 2.0), 20.0), 100.0
    calls = []
    (j,) = refine_jumps([_coarse(ramp)], _resampler(ramp, calls))
    assert j.causes == (CONTINUOUS,) and j.explained
    assert abs(j.refined_share - 0.25) < 1e-9 and len(calls) == 1  # an even spread, resolved at the first level


def test_a_step_stays_a_jump_at_every_level():
    def step(e):
        return ((10.0 if e < 2.9 else 40.0), 20.0), 100.0
    calls = []
    (j,) = refine_jumps([_coarse(step)], _resampler(step, calls), depth=3)
    assert j.causes == ("unexplained",) and not j.explained and j.refined_share > 0.99
    assert len(calls) == 3 and np.ptp(calls[-1]) <= 2.0 / 16 + 1e-9  # followed into a 1/16 of the step
    assert calls[-1].min() < 2.9 < calls[-1].max()


def test_a_step_on_a_wrapper_route_change_is_named():
    def step(e):
        return ((10.0 if e < 2.9 else 40.0), 20.0), 100.0
    (j,) = refine_jumps([_coarse(step)], _resampler(step, [], route_at_deg=2.9))
    assert "route change" in j.causes and j.explained and j.refined_share > REFINED_SHARE_MAX


def test_a_steep_part_inside_the_step_is_followed():
    # 30 of the 42 N within 0.1 deg: continuous, resolved only at the third level (sub-steps of 0.03 deg).
    def knee(e):
        return (10.0 + 6.0 * (e - 2.0) + 30.0 * np.clip((e - 2.9) / 0.1, 0.0, 1.0), 20.0), 100.0
    calls = []
    (j,) = refine_jumps([_coarse(knee)], _resampler(knee, calls))
    assert j.causes == (CONTINUOUS,) and len(calls) == 3 and j.refined_share <= REFINED_SHARE_MAX
    (j,) = refine_jumps([_coarse(knee)], _resampler(knee, []), depth=2)  # not resolved two levels deep
    assert j.causes == ("unexplained",) and j.refined_share > REFINED_SHARE_MAX


def test_a_resampled_study_that_misses_the_jump_explains_nothing():
    def ramp(e):
        return (10.0 + 15.0 * (e - 2.0), 20.0), 100.0

    def other(e):  # another study: the same slope, 30 N of reaction higher
        f, R = ramp(e)
        return f, R + 30.0

    (j,) = refine_jumps([_coarse(ramp)], _resampler(other, []))
    assert j.causes == ("unexplained", "resampled ends differ") and not j.explained


def test_a_min_max_tie_break_switch_is_named():
    rows = [_row("min-max-stress", 0, (10, 20), 100), _row("min-max-stress", 1, (40, 20), 100)]
    sols = [_Sol(tie_break="+1 %"), _Sol(tie_break="+5 %")]
    (j,) = find_jumps(_study(rows, sols=sols))
    assert "min-max tie-break slack" in j.causes and not j.explained
