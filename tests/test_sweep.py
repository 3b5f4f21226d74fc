"""Sweep specs: parsing, named errors before any work, the factorial expansion, the CLI's exit 2 (no computing)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.cli import main
from shoulder_drake.studies.sweep_spec import MAX_CASES, Sweep, sphere_directions

BASE = {"poses": {"plane_deg": [0, 45], "elevation_deg": {"start": 30, "stop": 60, "step": 15}},
        "loads": {"hand_load_N": [0, 10, 20]}, "methods": {"names": ["asfe", "sum-stress2"]},
        "what_ifs": [{"name": "intact"}, {"name": "tear", "disable": ["SSP1", "SSP2"]},
                     {"name": "no labrum", "labrum": False, "glenoid_version_deg": 10}]}


def _spec(**over) -> dict:
    d = {k: (dict(v) if isinstance(v, dict) else list(v)) for k, v in BASE.items()}
    d.update(over)
    return d


def test_expansion_is_the_factorial_product_in_a_fixed_order():
    sw = Sweep.from_dict(_spec())
    assert sw.shape == {"anatomies": 1, "poses": 6, "what_ifs": 3, "loads": 3, "methods": 2, "stabilities": 1}
    cases = list(sw.cases())
    assert len(cases) == sw.n_cases == 6 * 3 * 3 * 2
    assert [c.case_id for c in cases] == list(range(sw.n_cases))
    # the innermost factor varies fastest; the pose grid is plane-major, then elevation
    assert [c.method for c in cases[:2]] == ["asfe", "sum-stress2"]
    assert math.isclose(cases[0].pose.elevation, math.radians(30)) and cases[0].pose.plane_of_elevation == 0
    per_pose = 3 * 3 * 2
    assert cases[per_pose].pose.plane_of_elevation == 0 and math.isclose(cases[per_pose].pose.elevation,
                                                                         math.radians(45))
    assert math.isclose(cases[3 * per_pose].pose.plane_of_elevation, math.radians(45))
    assert cases[1].what_if.articular == sd.ArticularParameters()
    w = sw.what_ifs[2].articular
    assert w.labrum is False and math.isclose(w.version_rad, math.radians(10))
    assert sw.what_ifs[1].disable == ("SSP1", "SSP2")


def test_groups_share_pose_and_articular_variant():
    from shoulder_drake.studies.sweep_run import group_tasks

    sw = Sweep.from_dict(_spec())
    groups = group_tasks(sw)
    # two articular variants (intact and tear share one) x 6 poses
    assert len(groups) == 12
    assert sorted(c.case_id for g in groups for c in g.cases) == list(range(sw.n_cases))
    for g in groups:
        assert {c.what_if.articular for c in g.cases} == {g.articular}
    intact = [g for g in groups if g.articular == sd.ArticularParameters()]
    assert all(len(g.cases) == 2 * 3 * 2 for g in intact)  # intact + tear, 3 loads, 2 methods
    chunked = group_tasks(sw, max_cases=5)  # 12 cases -> 5 + 5 + 2, 6 cases -> 5 + 1
    assert len(chunked) == 6 * 3 + 6 * 2 and max(len(g.cases) for g in chunked) == 5
    assert sorted(c.case_id for g in chunked for c in g.cases) == list(range(sw.n_cases))
    assert [g.index for g in chunked] == list(range(len(chunked)))


def test_key_follows_the_factors_not_the_name():
    a, b = Sweep.from_dict(_spec()), Sweep.from_dict(_spec(name="other"))
    assert a.key == b.key
    assert Sweep.from_dict(_spec(loads={"hand_load_N": [0, 10]})).key != a.key


def test_zero_hand_load_is_one_case_whatever_the_directions():
    sw = Sweep.from_dict(_spec(loads={"hand_load_N": [0, 10], "hand_directions": {"sphere": 26}}))
    assert len(sw.loads) == 1 + 26


@pytest.mark.parametrize("patch, words", [
    ({"colour": 1}, ["spec", "colour", "allowed"]),
    ({"poses": {"elevation_deg": [30], "roll_deg": [0]}}, ["poses", "roll_deg"]),
    ({"loads": {"hand_load_n": [10]}}, ["loads", "hand_load_n"]),
    ({"what_ifs": [{"name": "x", "labrum_off": True}]}, ["what_ifs[0]", "labrum_off"]),
    ({"methods": {"names": ["asfe"], "criterion": "x"}}, ["methods", "criterion"]),
    ({"poses": {"elevation_deg": []}}, ["poses.elevation_deg", "empty"]),
    ({"methods": {"names": []}}, ["methods.names", "empty"]),
    ({"loads": {"hand_load_N": []}}, ["loads.hand_load_N", "empty"]),
    ({"what_ifs": []}, ["what_ifs", "empty"]),
    ({"poses": {"elevation_deg": [30, 200]}}, ["poses.elevation_deg", "200", "deg"]),
    ({"poses": {"elevation_deg": [0], "plane_deg": [180], "axial_deg": [0]}}, ["pose", "plane 180"]),
    ({"methods": {"names": ["sum-of-nothing"]}}, ["sum-of-nothing", "asfe"]),
    ({"methods": {"names": ["asfe"], "stability": ["geometric"]}}, ["geometric", "ratio"]),
    ({"loads": {"hand_load_N": [-5]}}, ["loads.hand_load_N[0]", "-5"]),
    ({"loads": {"hand_load_N": [10], "hand_directions": [[0, 0, 0]]}}, ["hand_directions[0]", "non-zero"]),
    ({"loads": {"named": ["+flexion"]}}, ["loads.named[0]", "+flexion", "+elevation"]),
    ({"what_ifs": [{"name": "x", "glenoid_version_deg": 60}]}, ["glenoid_version_deg", "60"]),
    ({"what_ifs": [{"name": "a"}, {"name": "a"}]}, ["what_ifs", "twice"]),
    ({"what_ifs": [{"disable": "SSP1"}]}, ["what_ifs[0].name"]),
    ({"max_cases": 10}, ["108 cases", "max_cases = 10"]),
    ({"max_cases": 0}, ["max_cases", "positive"]),
    ({"body_mass_kg": 1e6}, ["body_mass_kg"]),
])
def test_bad_specs_are_named_errors(patch, words):
    with pytest.raises(sd.InputError) as e:
        Sweep.from_dict(_spec(**patch))
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_missing_poses_and_a_mixed_pose_table():
    with pytest.raises(sd.InputError, match=r"\[poses\]"):
        Sweep.from_dict({"methods": {"names": ["asfe"]}})
    with pytest.raises(sd.InputError, match="list_deg cannot be combined"):
        Sweep.from_dict({"poses": {"list_deg": [[0, 30, 0]], "elevation_deg": [30]}})


def test_too_many_cases_is_refused_before_expanding():
    # 5000 x 5000 x 5000 poses would never fit in memory: the count is checked first
    big = {"poses": {"plane_deg": {"start": 0, "stop": 90, "step": 0.02}, "elevation_deg":
                     {"start": 10, "stop": 120, "step": 0.025}, "axial_deg": [0]}}
    with pytest.raises(sd.InputError, match="poses x"):
        Sweep.from_dict(big)
    with pytest.raises(sd.InputError, match=f"max_cases = {MAX_CASES}"):
        Sweep.from_dict({"poses": {"plane_deg": {"start": 0, "stop": 90, "step": 0.1},  # 991,901 poses x 2 loads
                                   "elevation_deg": {"start": 10, "stop": 120, "step": 0.1}},
                         "loads": {"hand_load_N": [0, 10]}})
    assert Sweep.from_dict(_spec(), max_cases=108).n_cases == 108
    with pytest.raises(sd.InputError, match="max_cases = 107"):
        Sweep.from_dict(_spec(), max_cases=107)


def test_toml_file_and_its_errors(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[poses]\nlist_deg = [[0, 30, 0], [45, 60, 10]]\n[methods]\nnames = ["sum-stress2"]\n'
                 '[[what_ifs]]\nname = "tear"\ndisable = "SSP1,SSP2"\n', encoding="utf-8")
    sw = Sweep.from_toml(p)
    assert sw.n_cases == 2 and sw.what_ifs[0].disable == ("SSP1", "SSP2")
    assert math.isclose(sw.poses[1].axial_rotation, math.radians(10))
    (tmp_path / "bad.toml").write_text("[poses\n", encoding="utf-8")
    with pytest.raises(sd.InputError, match="not valid TOML"):
        Sweep.from_toml(tmp_path / "bad.toml")
    with pytest.raises(sd.InputError, match="cannot be read"):
        Sweep.from_toml(tmp_path / "missing.toml")


def test_sphere_directions_26():
    d = sphere_directions(26)
    assert d.shape == (26, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert len({tuple(np.round(v, 9)) for v in d}) == 26
    for axis in np.eye(3):  # the six axes are among them, and every direction's opposite
        assert np.isclose(d @ axis, 1.0).sum() == 1 and np.isclose(d @ axis, -1.0).sum() == 1
    assert all(np.isclose(d @ -v, 1.0).sum() == 1 for v in d)


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=1, max_value=400))
def test_fibonacci_directions_are_unit_and_balanced(n):
    d = sphere_directions(n)
    assert d.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    if n >= 50:  # spread evenly: the mean direction is near zero
        assert np.linalg.norm(d.mean(axis=0)) < 0.05


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=6, max_size=6))
def test_case_count_is_the_product_of_the_factor_sizes(sizes):
    p, e, h, m, w, a = (s + 1 for s in sizes)
    spec = {"poses": {"plane_deg": [10.0 * i for i in range(p)], "elevation_deg": [20.0 + 10 * i for i in range(e)],
                      "axial_deg": [-10.0 + 5 * i for i in range(a)]},
            "loads": {"hand_load_N": [5.0 * (i + 1) for i in range(h)]},
            "methods": {"names": list(sd.METHODS[:m])}, "what_ifs": [{"name": f"w{i}"} for i in range(w)]}
    sw = Sweep.from_dict(spec)
    assert sw.n_cases == p * e * a * h * m * w == sum(1 for _ in sw.cases())


def test_cli_invalid_spec_exits_2_with_one_line_before_any_work(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[poses]\nelevation_deg = [30]\n[loads]\nhand_load_N = [10]\ncolor = "red"\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("shoulder-drake sweep: error: loads: unknown key ['color']")
    assert not out.exists()  # nothing was created, nothing computed
    empty = tmp_path / "empty.toml"
    empty.write_text("[poses]\nelevation_deg = []\n", encoding="utf-8")
    assert main(["sweep", str(empty), "--out", str(out)]) == 2
    assert "poses.elevation_deg is empty" in capsys.readouterr().err
    ok = tmp_path / "ok.toml"
    ok.write_text("[poses]\nelevation_deg = {start = 0, stop = 90, step = 1}\n", encoding="utf-8")
    assert main(["sweep", str(ok), "--out", str(out), "--max-cases", "50"]) == 2
    err = capsys.readouterr().err
    assert "91 cases" in err and "more than max_cases = 50" in err
    assert main(["sweep", str(ok), "--out", str(out), "--scheduler", "host:8786"]) == 2
    assert "--scheduler must be" in capsys.readouterr().err
    assert main(["sweep", str(ok), "--out", str(out), "--workers", "0"]) == 2
    assert "--workers must be a positive integer" in capsys.readouterr().err
    assert not out.exists()


def test_cli_invalid_spec_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[poses]\nelevation_deg = [30]\n[[what_ifs]]\nname = "x"\ndisable = "SSP1"\nlabrum = "no"\n',
                   encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "sweep", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "shoulder-drake sweep: error: what_ifs[0].labrum must be true or false, given 'no'."]
    assert r.stdout == "" and not (tmp_path / "o").exists()


def test_import_stays_light():
    r = subprocess.run([sys.executable, "-c", "import sys, shoulder_drake.studies.sweep, shoulder_drake; "
                        "print(sorted(m for m in ('dask', 'distributed', 'pandas', 'pyarrow', 'pydrake') "
                        "if m in sys.modules))"], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).parent)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
