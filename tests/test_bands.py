"""Moment arms against the published bands (issue 12): the T8 table, the band and sign rules, the harness."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from importlib import resources

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.errors import InputError, ModelError
from shoulder_drake.wrapping import BandCheck, T8Row, fmax_weighted_mean, moment_arm_bands, read_t8
from shoulder_drake.wrapping.bands import (
    BICEPS_ANGLES_RAD, MUSCLE_GROUPS, ROW_COLUMNS, T8_COLUMNS, band, band_records, in_band, parse_t8, sign_ok,
)

MM = 1e-3
#: sha256 of reference/T8_moment_arm_curves.csv in the project's reference collection (copied byte for byte).
T8_SHA256 = "39ba7c14546ea3e0fc64fe016bb2ad5bd99b6b7c05b78efebfc3265e54295d9d"


def _t8_bytes() -> bytes:
    return (resources.files("shoulder_drake") / "data" / "reference" / "T8_moment_arm_curves.csv").read_bytes()


def _row(value_mm, study="s1", plane="scaption", muscle="supraspinatus", angle_deg=30.0) -> T8Row:
    axis = "elevation" if plane == "scaption" else "axial_rotation"
    return T8Row(plane=plane, study=study, muscle=muscle, axis=axis, angle_rad=math.radians(angle_deg),
                 moment_arm_m=value_mm * MM, source="test")


# ------------------------------------------------------------------------------------------------ the packaged table
def test_packaged_t8_is_the_collection_copy_and_parses_completely():
    raw = _t8_bytes()
    assert hashlib.sha256(raw).hexdigest() == T8_SHA256
    rows = read_t8()
    assert len(rows) == 105
    assert sum(r.plane == "scaption" for r in rows) == 60 and sum(r.plane == "rotation" for r in rows) == 45
    assert all(r.source.strip() for r in rows)
    # read_t8 parses exactly this file, every line, with values converted to SI and nothing else changed.
    src = list(csv.DictReader(io.StringIO(raw.decode("utf-8"), newline="")))
    assert len(src) == len(rows)
    for r, s in zip(rows, src):
        angle_col = "gh_elevation_deg" if s["plane"] == "scaption" else "axial_rotation_deg"
        assert (r.plane, r.study, r.muscle, r.axis, r.source) == (s["plane"], s["study"], s["muscle"], s["axis"],
                                                                   s["source"])
        assert r.angle_rad == math.radians(float(s[angle_col]))
        assert r.moment_arm_m == float(s["moment_arm_mm"]) * MM
    assert parse_t8(raw.decode("utf-8"))[17].moment_arm_m == rows[17].moment_arm_m
    # The conventions the harness relies on: rotation rows at the side, scaption rows at zero axial rotation.
    assert all(float(s["gh_elevation_deg"]) == 0 for s in src if s["plane"] == "rotation")
    assert all(float(s["axial_rotation_deg"]) == 0 for s in src if s["plane"] == "scaption")
    assert {round(math.degrees(r.angle_rad)) for r in rows if r.plane == "scaption"} == set(range(15, 91, 15))
    assert {round(math.degrees(r.angle_rad)) for r in rows if r.plane == "rotation"} == set(range(-60, 61, 15))


def test_muscle_groups_follow_the_segment_table():
    with open(resources.files("shoulder_drake") / "data" / "muscle_segments.csv", newline="") as fh:
        by_muscle: dict[str, set[str]] = {}
        for r in csv.DictReader(fh):
            by_muscle.setdefault(r["muscle"], set()).add(r["id"])
    for name, segs in MUSCLE_GROUPS.items():
        if "deltoid" not in name:
            assert set(segs) == by_muscle[name.replace(" ", "_")], name
    deltoid = [s for name, segs in MUSCLE_GROUPS.items() if "deltoid" in name for s in segs]
    assert sorted(deltoid) == sorted(by_muscle["deltoid"]) and len(deltoid) == len(set(deltoid))
    assert MUSCLE_GROUPS["anterior deltoid"] == ("DEL1",) and MUSCLE_GROUPS["posterior deltoid"] == ("DEL5", "DEL6")
    assert {r.muscle for r in read_t8()} <= set(MUSCLE_GROUPS)


@pytest.mark.parametrize("edit, match", [
    (lambda r: {**r, "axis": "elevation"} if r["plane"] == "rotation" else r, "axis"),
    (lambda r: {**r, "source": " "}, "source"),
    (lambda r: {**r, "plane": "flexion"}, "plane"),
    (lambda r: {**r, "moment_arm_mm": "about 3"}, "number"),
])
def test_malformed_table_is_refused(edit, match):
    src = list(csv.DictReader(io.StringIO(_t8_bytes().decode("utf-8"), newline="")))
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=list(T8_COLUMNS))
    w.writeheader()
    w.writerows(edit(r) for r in src)
    with pytest.raises(ModelError, match=match):
        parse_t8(out.getvalue())


# ------------------------------------------------------------------------------------------------ the rules
def test_fmax_weighted_mean_is_the_moment_arm_of_the_summed_force():
    # Two segments, 100 N at 10 mm and 300 N at 30 mm: (100*10 + 300*30) / 400 = 25 mm, not the plain mean 20 mm.
    assert fmax_weighted_mean([10 * MM, 30 * MM], [100.0, 300.0]) == pytest.approx(25 * MM, abs=1e-15)
    assert fmax_weighted_mean([-4 * MM, -4 * MM, -4 * MM], [1.0, 50.0, 900.0]) == pytest.approx(-4 * MM)
    # Moment of the summed force about an axis = sum of the segments' moments (F_i r_i), divided by sum F_i.
    r, f = np.array([0.012, -0.003, 0.020]), np.array([210.0, 80.0, 45.0])
    assert fmax_weighted_mean(r, f) * f.sum() == pytest.approx(float(np.sum(f * r)))
    with pytest.raises(InputError, match="fmax_N"):
        fmax_weighted_mean([0.01, 0.02], [100.0, 0.0])
    with pytest.raises(InputError, match="fmax_N"):
        fmax_weighted_mean([0.01, 0.02], [100.0])


def test_band_edges_are_in_and_just_beyond_is_out():
    studies = [10 * MM, 20 * MM]
    assert band(studies) == pytest.approx((5 * MM, 25 * MM))
    assert in_band(25 * MM, studies) and in_band(5 * MM, studies)  # exactly 5 mm outside the range: in
    assert not in_band(25.001 * MM, studies) and not in_band(4.999 * MM, studies)  # 5.001 mm: out
    assert in_band(15 * MM, studies)
    # Digitised values whose widened edge is not exact in binary (19 mm + 5 mm).
    assert in_band(0.024, [0.019]) and in_band(0.014, [0.019]) and not in_band(0.024001, [0.019])
    assert in_band(1 * MM, [0.0], tolerance_m=1 * MM) and not in_band(1.001 * MM, [0.0], tolerance_m=1 * MM)
    with pytest.raises(InputError, match="tolerance_m"):
        band(studies, tolerance_m=-1e-3)


def test_band_records_on_synthetic_rows():
    rows = [
        _row(-20, plane="rotation", muscle="infraspinatus", angle_deg=0.0),
        _row(10, "a", angle_deg=45.0), _row(20, "b", angle_deg=45.0),
        _row(10, "a", angle_deg=15.0), _row(12, "b", angle_deg=15.0), _row(30, "c", angle_deg=15.0),
    ]
    model = {("scaption", 15): 35.0, ("scaption", 45): 25.001, ("rotation", 0): 2.0}
    recs = band_records(rows, lambda p, m, a: model[(p, round(math.degrees(a)))] * MM)
    assert [(r.plane, round(math.degrees(r.angle_rad))) for r in recs] == [("scaption", 15), ("scaption", 45),
                                                                          ("rotation", 0)]
    r15, r45, rot = recs
    assert r15.studies == ("a", "b", "c") and r15.study_value_m("c") == pytest.approx(30 * MM)
    assert (r15.band_lo_m, r15.band_hi_m) == pytest.approx((5 * MM, 35 * MM))
    assert r15.in_band and r15.outside_m == 0.0  # on the upper edge
    assert not r45.in_band and r45.outside_m == pytest.approx(0.001 * MM, abs=1e-12)
    assert r45.sign_ok
    assert not rot.in_band and not rot.sign_ok  # a -20 mm study against +2 mm
    assert r15.segments == MUSCLE_GROUPS["supraspinatus"]
    check = BandCheck(anatomy_id="synthetic", tolerance_m=5 * MM, sign_threshold_m=5 * MM, records=recs)
    assert check.fractions == pytest.approx({"scaption": 0.5, "rotation": 0.0, "overall": 1 / 3})
    assert check.per_muscle() == {"scaption": {"supraspinatus": (1, 2)}, "rotation": {"infraspinatus": (0, 1)}}
    assert check.wrong_sign == (rot,)
    assert not check.biceps_abducts  # not evaluated
    d = check.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["counts"]["overall"] == {"in_band": 1, "n": 3} and len(d["wrong_sign"]) == 1
    assert [list(r) for r in check.rows()] == [list(ROW_COLUMNS)] * 3
    assert check.rows()[1]["model_mm"] == "25.001" and check.rows()[1]["in_band"] is False
    assert repr(check).startswith("BandCheck(anatomy_id='synthetic'")
    with pytest.raises(InputError, match="twice"):
        band_records(rows + [_row(11, "a", angle_deg=45.0)], lambda p, m, a: 0.0)


@pytest.mark.parametrize("studies_mm, model_mm, ok", [
    ([10, 12], -1, False),    # all abduct, all >= 5 mm, model adducts
    ([-6, -30], 0.5, False),
    ([5, 9], -0.1, False),    # 5 mm exactly is large enough
    ([10, 12], 1, True),
    ([10, 12], 0.0, True),    # zero has no sign
    ([10, 4.9], -1, True),    # one study below 5 mm
    ([10, -10], -1, True),    # studies disagree
    ([0.0], -3, True),
])
def test_sign_rule(studies_mm, model_mm, ok):
    assert sign_ok(model_mm * MM, [v * MM for v in studies_mm]) is ok


def test_harness_refuses_bad_arguments_before_wrapping(anatomy):
    a = anatomy
    with pytest.raises(InputError, match="tolerance_m"):
        moment_arm_bands(a, tolerance_m=-0.005)
    with pytest.raises(InputError, match="processes"):
        moment_arm_bands(a, processes=0)
    with pytest.raises(InputError, match="step_rad"):
        moment_arm_bands(a, step_rad=0.0)
    with pytest.raises(InputError, match="anatomy"):
        moment_arm_bands("default")
    with pytest.raises(InputError, match="options"):
        moment_arm_bands(a, options={"node_spacing_m": 1e-3})


# ------------------------------------------------------------------------------------------------ the default anatomy
@pytest.fixture(scope="module")
def check(anatomy) -> BandCheck:
    return moment_arm_bands(anatomy)


def test_default_anatomy_structure_and_supraspinatus(anatomy, check):
    rows = read_t8()
    keys = {(r.plane, r.muscle, round(math.degrees(r.angle_rad))) for r in rows}
    assert len(check.records) == len(keys) == 93
    assert {(r.plane, r.muscle, round(math.degrees(r.angle_rad))) for r in check.records} == keys
    assert len(check.select("scaption")) == 48 and len(check.select("rotation")) == 45
    for r in check.records:
        assert math.isfinite(r.model_m) and r.band_lo_m < r.band_hi_m
        assert r.in_band == (r.band_lo_m - 1e-9 <= r.model_m <= r.band_hi_m + 1e-9)
        assert r.segments == MUSCLE_GROUPS[r.muscle]
    k, n = check.count()
    assert check.fractions["overall"] == k / n and 0 <= k <= n
    assert check.count("scaption")[0] + check.count("rotation")[0] == k
    # The supraspinatus is in its band at every scaption angle (15-90 deg) on the landed model.
    assert [r.in_band for r in check.select("scaption", "supraspinatus")] == [True] * 6
    # Signs of the plumbing: the infraspinatus rotates externally and the subscapularis internally at the side.
    assert all(r.model_m < 0 for r in check.select("rotation", "infraspinatus"))
    assert all(r.model_m > 0 for r in check.select("rotation", "subscapularis"))
    # BICL check at 0, 15, 30, 45, 60 deg, reported separately from the T8 fraction.
    assert [b.angle_rad for b in check.biceps] == list(BICEPS_ANGLES_RAD)
    assert all(b.abducts == (b.moment_arm_m > 0) for b in check.biceps)
    assert check.biceps_abducts == all(b.abducts for b in check.biceps)
    assert len(check.curves) == 13
    d = check.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(d["fraction_in_band"]) == {"scaption", "rotation", "overall"}
    assert len(d["biceps_long_head"]["angles"]) == 5 and len(d["records"]) == 93


def test_default_anatomy_value_is_the_weighted_mean_of_the_paths(anatomy, check):
    """The recorded muscle value is the Fmax-weighted elevation moment arm of its segments at that pose."""
    ids = MUSCLE_GROUPS["supraspinatus"]
    mp = sd.wrap(anatomy, sd.Pose(0.0, math.radians(30.0), 0.0), muscles=ids)
    want = fmax_weighted_mean([mp[s].moment_arms_m[0] for s in ids], [anatomy.muscle(s).fmax_N for s in ids])
    rec = next(r for r in check.select("scaption", "supraspinatus") if round(math.degrees(r.angle_rad)) == 30)
    assert rec.model_m == pytest.approx(want, abs=0.05 * MM)
