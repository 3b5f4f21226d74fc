"""Consistent API values (issue 16): one force-status vocabulary, StudyRow in SI, str paths, muscle names."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.errors import InputError
from shoulder_drake.forces import METHODS, ForceProblem, arm_weight, solve_forces, torque
from shoulder_drake.forces.results import BALANCED, STATUSES, make_solution
from shoulder_drake.studies import elevation_study
from shoulder_drake.studies.results import ROW_COLUMNS

POSE = sd.Pose(0.0, np.radians(30.0), 0.0)


def planar(M):
    """Two muscles on the elevation axis; external moment -M."""
    ax = POSE.motion_axes
    m = np.array([[0.02, 0.0, 0.0], [0.03, 0.0, 0.0]])
    u = np.tile([0.0, 0.0, 1.0], (2, 1))
    return ForceProblem.from_arrays(POSE, ["M0", "M1"], m, u, np.array([2e-4, 5e-4]), torque(-M * ax.elevation))


@pytest.mark.parametrize("method", METHODS)
def test_every_method_says_solved_and_keeps_its_own_word(method):
    s = solve_forces(planar(6.0), method)
    assert s.status == "solved" and s.balanced and BALANCED == ("solved",)
    assert s.detail("method_status") == ("converged" if method == "asfe" else "optimal")
    assert s.to_dict()["status"] == "solved" and s.to_dict()["details"]["method_status"] == s.detail("method_status")


@pytest.mark.parametrize("method", METHODS)
def test_every_method_says_infeasible_for_the_same_impossible_load(method):
    # Fmax of the two muscles (1e6 N/m2 x PCSA) gives at most 0.02*200+0.03*500 = 19 N m: 1000 N m is impossible.
    s = solve_forces(planar(1000.0), method)
    assert s.status == "infeasible" and not s.balanced and s.status in STATUSES


def test_unknown_status_is_refused():
    with pytest.raises(ValueError, match="status must be one of"):
        make_solution(planar(6.0), "x", "optimal-ish", np.zeros(2), None, 0.0)


def test_given_forces_keep_their_status(anatomy):
    from shoulder_drake.forces import given_solution

    paths = sd.wrap(anatomy, POSE)
    prob = ForceProblem.from_paths(anatomy, paths, arm_weight(POSE))
    assert given_solution(prob, {"SSP1": 10.0}).status == "given"


# -- muscle names where a user names muscles --------------------------------------------------

def test_muscle_names_stand_for_their_segments(anatomy):
    ids = lambda sel: [m.id for m in anatomy.select(sel)]  # noqa: E731
    assert ids("supraspinatus") == ["SSP1", "SSP2"]
    assert ids("Teres minor, DEL1") == ["TMIN1", "TMIN2", "DEL1"]
    assert ids(["teres-minor", "TMIN1"]) == ["TMIN1", "TMIN2"]  # each once
    assert ids("rotator_cuff") == [m.id for m in anatomy.muscles if m.is_rotator_cuff]
    assert ids("ssp1") == ["SSP1"]  # ids case-insensitively
    with pytest.raises(InputError, match=r"muscle_ids: unknown muscle id 'supraspinatous'.*supraspinatus"):
        anatomy.select("supraspinatous")


def test_disable_by_muscle_name_is_disable_by_ids(anatomy):
    paths = sd.wrap(anatomy, POSE)
    by_name = ForceProblem.from_paths(anatomy, paths, arm_weight(POSE), disable="supraspinatus")
    by_ids = ForceProblem.from_paths(anatomy, paths, arm_weight(POSE), disable=("SSP1", "SSP2"))
    assert np.array_equal(by_name.enabled, by_ids.enabled)
    assert [i for i, e in zip(by_name.ids, by_name.enabled) if not e] == ["SSP1", "SSP2"]
    with pytest.raises(InputError, match="disable: unknown muscle id 'deltoids'"):
        ForceProblem.from_paths(anatomy, paths, arm_weight(POSE), disable="deltoids")


def test_cli_paths_takes_muscle_names(capsys):
    import json

    from shoulder_drake.cli import main

    assert main(["paths", "--elevation-deg", "30", "--muscles", "supraspinatus", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [s["id"] for s in d["segments"]] == ["SSP1", "SSP2"]


# -- StudyRow in SI, write() with str or PathLike --------------------------------------------------

@pytest.fixture(scope="module")
def one_pose(anatomy):
    # A single pose where a list is expected; the supraspinatus named as a muscle.
    return elevation_study(anatomy, np.radians(30.0), ("asfe", "sum-stress2"), disable="supraspinatus")


def test_single_pose_and_names_in_the_study(one_pose):
    assert len(one_pose.rows) == 2 and one_pose.parameters["disable"] == ["SSP1", "SSP2"]
    for r in one_pose.rows:
        assert r.forces_N[0] == r.forces_N[1] == 0.0


def test_study_row_is_si_with_report_unit_properties(one_pose):
    for r, sol, eq in zip(one_pose.rows, one_pose.solutions, one_pose.equilibria):
        assert r.elevation_rad == pytest.approx(np.radians(30.0), abs=1e-15) and r.elevation_deg == 30.0
        assert r.equilibrium_status == "converged"
        assert r.contact_area_m2 == eq.contact_area_m2 and r.peak_pressure_Pa == eq.peak_pressure_Pa
        assert r.contact_area_mm2 == pytest.approx(1e6 * eq.contact_area_m2, rel=1e-14)
        assert r.peak_pressure_MPa == pytest.approx(1e-6 * eq.peak_pressure_Pa, rel=1e-14)
        tr_G_m = (r.translation_superior_m, r.translation_anterior_m, r.translation_lateral_m)
        assert np.allclose(tr_G_m, np.asarray(eq.translation_mm) * 1e-3, rtol=1e-14, atol=0)
        assert 1e-5 < abs(r.translation_superior_m) < 2e-3  # metres: ~0.1-1 mm
        assert r.body_weight_N == pytest.approx(75.0 * 9.81)
        assert r.joint_reaction_percent_bw == pytest.approx(100 * sol.joint_reaction_N / (75.0 * 9.81))
        d = r.to_dict()
        assert "translation_superior_m" in d and "peak_pressure_Pa" in d and "translation_superior_mm" not in d


@pytest.mark.parametrize("kind", [str, Path])
def test_write_accepts_str_and_pathlike(one_pose, tmp_path, kind):
    out = kind(tmp_path / f"out_{kind.__name__}")
    files = one_pose.write(out)
    assert [p.name for p in files] == ["elevation.csv", "elevation.json"] and all(p.exists() for p in files)
    with open(files[0], newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:len(ROW_COLUMNS)] == list(ROW_COLUMNS)
    for row, r in zip(rows, one_pose.rows):  # the CSV is in the report units its column names say
        assert float(row["translation_superior_mm"]) == pytest.approx(r.translation_superior_mm, rel=1e-5)
        assert float(row["peak_pressure_MPa"]) == pytest.approx(r.peak_pressure_MPa, rel=1e-5)
        assert float(row["contact_area_mm2"]) == pytest.approx(r.contact_area_m2 * 1e6, rel=1e-5)
        assert row["force_status"] == "solved"


def test_wrapping_takes_muscle_names_and_a_single_pose(anatomy):
    pose = sd.Pose.from_degrees(0, 30, 0)
    assert sd.wrap(anatomy, pose, muscles="supraspinatus").ids == ("SSP1", "SSP2")
    one = sd.wrap_many(anatomy, pose, muscles="SSP1,teres minor")
    assert len(one) == 1 and one[0].ids == ("SSP1", "TMIN1", "TMIN2")
    with pytest.raises(sd.InputError, match="unknown muscle id 'nope'"):
        sd.wrap(anatomy, pose, muscles="nope")
