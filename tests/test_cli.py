"""`shoulder-drake anatomy` output."""

from __future__ import annotations

import json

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
