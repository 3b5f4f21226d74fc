"""The integrated elevation study: pipeline, physical identities, what-ifs, reproducibility, bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.errors import InputError

from shoulder_drake.studies import elevation_study

REQUIRED_COLUMNS = ("method", "elevation_deg", "joint_reaction_N", "translation_superior_mm",
                    "translation_anterior_mm", "rc_supplement_fraction", "stability_ratio")


@pytest.fixture(scope="module")
def study(anatomy):
    return elevation_study(anatomy, np.radians([0.0, 30.0, 60.0]), ("asfe", "sum-stress2"))


def test_rows_balance_and_seat(anatomy, study):
    assert len(study.rows) == 6 and [r.method for r in study.rows[:3]] == ["asfe"] * 3
    for r, sol, eq in zip(study.rows, study.solutions, study.equilibria):
        assert r.force_status == "solved"
        # Enforced: the reaction within the contact model's limit times the margin.
        assert r.stable and r.stability_ratio <= r.stability_limit * (1 + 1e-6)
        # The seat found by the contact stage balances the reaction the forces stage produced.
        assert r.equilibrium_status == "converged"
        assert eq.residual_N <= 1e-3 * r.joint_reaction_N + 0.01
        assert np.linalg.norm(eq.contact_force_J_N + sol.joint_reaction_J_N) <= 1e-3 * r.joint_reaction_N + 0.01
        assert abs(r.translation_superior_mm) < 1.5 and abs(r.translation_anterior_mm) < 1.5
        assert r.contact_area_mm2 > 0 and r.peak_pressure_MPa > 0
        assert np.isclose(r.shear_N, np.hypot(r.superior_shear_N, r.anterior_shear_N))
        assert np.isclose(r.joint_reaction_bw, r.joint_reaction_N / (75.0 * 9.81))
    asfe = study.method_rows("asfe")
    assert asfe[2].joint_reaction_N > asfe[1].joint_reaction_N > asfe[0].joint_reaction_N
    t = study.timings_s
    stages = ("contact_build", "stability_table", "forces", "equilibrium")
    # The stages are timed one after another inside the total; the wrapping ran beside the first two.
    assert all(t[k] > 0 for k in stages if k != "stability_table") and sum(t[k] for k in stages) <= t["total"]
    assert 0 < t["wrapping"] <= t["total"] - t["forces"] - t["equilibrium"]
    # The paths came back from the worker pickled: read-only again, as if wrapped in this process.
    assert not any(p.points.flags.writeable for mp in study.paths for p in mp)


def test_limits_are_the_contact_model_ratios_times_the_margin(study):
    lim = np.asarray(study.stability_limits)
    comp = study.parameters["stability_compressions_N"]
    assert lim.shape == (len(comp), 8) and list(comp) == sorted(comp)
    # The ratio falls with compression in every direction.
    assert np.all(np.diff(lim, axis=0) < 0)
    r = study.rows[1]
    assert r.stability_limit <= 0.95 * lim.max() + 1e-9


def test_written_table_has_the_issue_columns_and_provenance(anatomy, study, tmp_path):
    csv_path, json_path = study.write(tmp_path)
    # A plain table, header first, that the standard csv module reads as it is.
    with csv_path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    data = json.loads(json_path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    params = data["parameters"]
    assert params["anatomy"] == anatomy.identifier and params["shoulder_drake_version"] == sd.__version__
    assert params["articular"]["labrum"] is True and params["stability_margin"] == 0.95
    assert params["elevations_deg"] == [0.0, 30.0, 60.0]
    assert len(rows) == 6
    assert {r["anatomy"] for r in rows} == {anatomy.identifier}
    assert {r["shoulder_drake_version"] for r in rows} == {sd.__version__}
    for c in REQUIRED_COLUMNS + tuple(f"force_{i}_N" for i in anatomy.muscle_ids):
        assert c in rows[0], c
    assert float(rows[1]["joint_reaction_N"]) == pytest.approx(study.rows[1].joint_reaction_N, rel=1e-5)
    assert data["ids"] == list(anatomy.muscle_ids) and len(data["rows"]) == 6
    assert data["rows"][1]["joint_reaction_N"] == pytest.approx(study.rows[1].joint_reaction_N)


def test_figures_drawn_on_two_processes_are_the_same_files(study, tmp_path):
    import pickle
    from dataclasses import replace

    from shoulder_drake.studies.figures import FIGURES, write_figures

    one = write_figures(study, tmp_path / "one", processes=1)
    two = write_figures(study, tmp_path / "two", processes=2)
    assert [p.name for p in one] == [p.name for p in two] == list(FIGURES)
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(one, two))
    # Spawned workers (macOS, Windows; forkserver) get the study by pickle: what write_figures sends must pickle.
    light = pickle.loads(pickle.dumps(replace(study, paths=(), solutions=(), equilibria=(), contact_plant=None)))
    assert light.rows == study.rows and dict(light.parameters) == dict(study.parameters)
    assert np.array_equal(light.moment_arms_m, study.moment_arms_m)
    with pytest.raises(sd.InputError, match="names"):
        write_figures(study, tmp_path, names=("fig99.png",))


def test_same_numbers_run_to_run_and_on_one_process(anatomy, study):
    """The fixture ran on two processes (wrapping beside the contact build, the methods shared out)."""
    from shoulder_drake.studies.bench import _numbers
    from shoulder_drake.studies.elevation import _method_groups

    again = elevation_study(anatomy, np.radians([0.0, 30.0, 60.0]), ("asfe", "sum-stress2"), processes=1)
    assert _numbers(again) == _numbers(study)
    assert _method_groups(("asfe", "sum-stress2"), 2) == [("asfe",), ("sum-stress2",)]
    groups = _method_groups(sd.METHODS, 2)
    assert len(groups) == 2 and sorted(m for g in groups for m in g) == sorted(sd.METHODS)
    assert all(list(g) == [m for m in sd.METHODS if m in g] for g in groups)  # each in the given order
    assert _method_groups(sd.METHODS, 1) == [tuple(sd.METHODS)]


def test_supraspinatus_tear_shifts_load_to_the_deltoid(anatomy):
    ids = anatomy.muscle_ids
    e = np.radians([30.0])
    intact = elevation_study(anatomy, e, "sum-stress2").rows[0]
    torn = elevation_study(anatomy, e, "sum-stress2", disable=("SSP1", "SSP2")).rows[0]
    assert torn.forces_N[ids.index("SSP1")] == 0 and torn.forces_N[ids.index("SSP2")] == 0
    deltoid = [ids.index(f"DEL{k}") for k in range(1, 7)]
    assert sum(torn.forces_N[i] for i in deltoid) > sum(intact.forces_N[i] for i in deltoid)
    assert torn.stable and torn.equilibrium_status == "converged"
    # The comma-separated form ForceProblem accepts means the same here.
    same = elevation_study(anatomy, e, "sum-stress2", disable="SSP1,SSP2").rows[0]
    assert same.forces_N == torn.forces_N


def test_labrum_removal_lowers_the_limits(anatomy):
    from shoulder_drake.anatomy.articular import ArticularParameters

    e = np.radians([30.0])
    intact = elevation_study(anatomy, e, "asfe")
    bare = elevation_study(anatomy, e, "asfe", articular=ArticularParameters(labrum=False))
    assert np.all(np.asarray(bare.stability_limits) < np.asarray(intact.stability_limits))
    assert bare.parameters["articular"]["labrum"] is False


def test_heavy_loads_extend_the_stability_table(anatomy):
    st = elevation_study(anatomy, np.radians([60.0]), "sum-stress2", hand_load_N=40.0)
    comp = st.parameters["stability_compressions_N"]
    assert len(comp) > 4 and max(r.compression_N for r in st.rows) <= comp[-1]
    assert len(st.stability_limits) == len(comp)


def test_custom_load_callable_and_fixed(anatomy):
    from shoulder_drake.forces import arm_weight

    e = np.radians([30.0])
    base = elevation_study(anatomy, e, "sum-force2").rows[0]
    same = elevation_study(anatomy, e, "sum-force2", load=lambda pose: arm_weight(pose)).rows[0]
    assert same.joint_reaction_N == pytest.approx(base.joint_reaction_N, rel=1e-9)
    fixed = arm_weight(sd.Pose(0.0, e[0], 0.0))
    assert elevation_study(anatomy, e, "sum-force2", load=fixed).rows[0].joint_reaction_N == \
        pytest.approx(base.joint_reaction_N, rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(method="bogus"), "method"),
    (dict(method=("asfe", "asfe")), "twice"),
    (dict(method=()), "method"),
    (dict(elevations_rad=[np.nan]), "elevations_rad"),
    (dict(elevations_rad=[3.0]), "elevations_rad"),
    (dict(elevations_rad=[]), "elevations_rad"),
    (dict(stability="strong"), "stability"),
    (dict(stability_margin=1.5), "stability_margin"),
    (dict(disable=("NOPE",)), "disable"),
    (dict(body_mass_kg=-3.0), "body_mass_kg"),
    (dict(load="heavy"), "load"),
    (dict(load=lambda p: None, hand_load_N=5.0), "hand_load_N"),
])
def test_bad_input_is_refused(anatomy, kwargs, match):
    args = dict(elevations_rad=np.radians([30.0]), method="asfe")
    args.update(kwargs)
    e = args.pop("elevations_rad")
    with pytest.raises(InputError, match=match):
        elevation_study(anatomy, e, **args)


def test_figure_references_exist_with_citations():
    from shoulder_drake.resources import reference_rows, short_citation
    from shoulder_drake.studies.figures import EMG_REFS, GROUPS, MOMENT_ARM_REFS, MOMENT_ARM_VALUES, _ref_text

    t4, t6 = reference_rows("T4_moment_arms"), reference_rows("T6_EMG_activity")
    for table, refs in ((t4, MOMENT_ARM_REFS), (t6, EMG_REFS)):
        for group, rows in refs.items():
            assert group in GROUPS
            for rid, _ in rows:
                assert rid in table and any(ch.isdigit() for ch in short_citation(table[rid]))
    for group, ids in MOMENT_ARM_VALUES.items():
        assert group in GROUPS and all(float(t4[i]["value"]) for i in ids)
    text = " ".join(_ref_text(t4, ["T4-001"]).split())  # unwrapped
    assert "(Liu et al. 1997, T4-001)" in text
