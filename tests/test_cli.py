"""`shoulder-drake anatomy` output."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shoulder_drake.cli import main


def test_anatomy_json(capsys):
    assert main(["anatomy", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["muscles"]) == 27
    m = d["muscles"][0]
    for key in ("id", "pcsa_m2", "fmax_N", "origin_m", "insertion_m", "origin_body", "insertion_body",
                "snap_distance_m"):
        assert key in m
    assert len(d["head_center_m"]) == 3 and 0.02 < d["head_radius_m"] < 0.026
    assert set(d["registration"]) >= {"humerus_rms_m", "scapula_rms_m", "scale"}
    assert set(d["glenoid"]) >= {"center_m", "normal", "height_m", "width_m"}


def test_console_script_exits_with_the_command_code_and_flushes_its_output(tmp_path):
    """The console entry (``run``: the command, its exit hooks, then a hard exit) loses no output and no code."""
    import subprocess
    import sys

    ok = subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "anatomy", "--json"], capture_output=True,
                        text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert len(json.loads(ok.stdout)["muscles"]) == 27  # the whole document arrived
    bad = subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "paths", "--elevation-deg", "500"],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "elevation" in bad.stderr


def test_anatomy_table(capsys):
    assert main(["anatomy"]) == 0
    out = capsys.readouterr().out
    assert "SSP1" in out and "registration residuals" in out


def test_anatomy_bad_mesh(capsys, tmp_path):
    assert main(["anatomy", "--humerus-mesh", str(tmp_path / "x.stl")]) == 2
    assert "humerus_mesh" in capsys.readouterr().err


def test_bad_vector_argument():
    with pytest.raises(SystemExit):
        main(["anatomy", "--scapula-joint-center-m", "1,2"])


def test_paths_json(capsys):
    assert main(["paths", "--elevation-deg", "30", "--muscles", "SSP1,DEL3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [s["id"] for s in d["segments"]] == ["SSP1", "DEL3"]
    s = d["segments"][0]
    for key in ("length_m", "moment_arm_m", "line_of_action", "contact_bodies", "min_clearance_m"):
        assert key in s
    assert set(s["moment_arm_m"]) == {"elevation", "plane_of_elevation", "axial_rotation"}
    assert s["moment_arm_m"]["elevation"] > 0.01  # supraspinatus abducts
    assert "wall_time_s" in d


def test_paths_bad_pose(capsys):
    assert main(["paths", "--elevation-deg", "200"]) == 2
    assert "elevation" in capsys.readouterr().err


def test_forces_json_and_infeasible_exit_code(capsys):
    assert main(["forces", "--method", "sum-activation2", "--stability", "ratio", "--elevation-deg", "30",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("method", "status", "forces_N", "joint_reaction_N", "joint_reaction_magnitude_N", "stability_ratio",
                "stable", "rotator_cuff_supplement_fraction", "residual_moment_Nm", "wall_time_s"):
        assert key in d
    assert d["status"] == "solved" and len(d["forces_N"]) == 27
    assert main(["forces", "--method", "asfe", "--torque-Nm", "0,0,400", "--frame", "joint", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "infeasible"


def test_forces_disable(capsys):
    assert main(["forces", "--method", "sum-force2", "--elevation-deg", "30", "--disable", "SSP1,SSP2",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["forces_N"]["SSP1"] == 0.0 and d["forces_N"]["SSP2"] == 0.0


def test_stability_ratios_json(capsys):
    assert main(["stability-ratios", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert list(d["directions"]) == ["superior", "antero-superior", "anterior", "antero-inferior", "inferior",
                                     "postero-inferior", "posterior", "postero-superior"]
    assert all(0.2 < v < 0.7 for v in d["directions"].values())


def test_equilibrium_json(capsys, tmp_path):
    assert main(["forces", "--method", "sum-force2", "--elevation-deg", "30", "--json"]) == 0
    forces = tmp_path / "forces.json"
    forces.write_text(capsys.readouterr().out)
    assert main(["equilibrium", "--elevation-deg", "30", "--forces-json", str(forces), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["status"] == "converged"
    assert set(d["translation_mm"]) == {"superior", "anterior", "lateral"}
    for key in ("contact_force_N", "contact_area_mm2", "peak_pressure_MPa", "residual_N", "wall_time_s"):
        assert key in d
    assert abs(d["contact_force_N"] - np.linalg.norm(d["joint_reaction_N"])) < 1.0
    bad = tmp_path / "bad.json"
    bad.write_text('{"XYZ": 3}')
    assert main(["equilibrium", "--forces-json", str(bad)]) == 2


def test_elevation_command_writes_outputs(capsys, tmp_path):
    assert main(["elevation", "--out", str(tmp_path), "--elevations-deg", "10", "20", "10", "--methods",
                 "sum-stress2", "--disable", "SSP1,SSP2", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    names = {p.rsplit("/", 1)[-1] for p in d["files"]}
    assert {"elevation.csv", "elevation.json", "fig36_moment_arms.png", "fig37_muscle_forces.png",
            "fig38_joint_reaction.png", "fig39_translations.png", "fig40_rc_supplement.png"} <= names
    header = (tmp_path / "elevation.csv").read_text().splitlines()[0].split(",")
    for col in ("method", "elevation_deg", "joint_reaction_N", "translation_superior_mm", "translation_anterior_mm",
                "rc_supplement_fraction", "stability_ratio", "force_SSP1_N"):
        assert col in header
    assert d["parameters"]["disable"] == ["SSP1", "SSP2"]


def test_elevation_defaults_are_the_main_job():
    from shoulder_drake.cli import build_parser
    from shoulder_drake.forces import METHODS

    args = build_parser().parse_args(["elevation", "--out", "x"])
    from shoulder_drake.studies import DEFAULT_BODY_MASS_KG, DEFAULT_PROCESSES, DEFAULT_STABILITY_MARGIN

    assert args.methods.split(",") == list(METHODS)
    assert tuple(args.elevations_deg) == (0.0, 80.0, 10.0) and args.stability == "ratio"
    assert (args.body_mass_kg, args.stability_margin, args.processes) == \
        (DEFAULT_BODY_MASS_KG, DEFAULT_STABILITY_MARGIN, DEFAULT_PROCESSES)


def test_elevation_bad_range(capsys, tmp_path):
    assert main(["elevation", "--out", str(tmp_path), "--elevations-deg", "40", "10", "10"]) == 2
    assert "--elevations-deg" in capsys.readouterr().err
    assert main(["elevation", "--out", str(tmp_path), "--methods", "asfe,nope"]) == 2
    assert "method" in capsys.readouterr().err


def test_view_bad_elevation(capsys):
    assert main(["view", "--elevation-deg", "200"]) == 2
    assert "--elevation-deg" in capsys.readouterr().err
