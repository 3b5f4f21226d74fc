"""Muscle table reading and validation."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from conftest import default_table, write_csv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.anatomy.muscles import REQUIRED_COLUMNS, default_muscle_table_path


def test_default_table_has_27_segments():
    rows = sd.read_muscle_table()
    assert len(rows) == 27
    assert len({r.id for r in rows}) == 27
    assert {r.group for r in rows} == {"rotator_cuff", "deltoid", "other"}
    for r in rows:
        assert np.isclose(np.linalg.norm(r.initial_direction), 1.0)


def test_fmax_is_specific_tension_times_pcsa(anatomy):
    with default_muscle_table_path().open() as fh:
        table = {r["id"]: float(r["fmax_N"]) for r in csv.DictReader(fh)}
    for m in anatomy.muscles:
        assert m.fmax_N == pytest.approx(0.8e6 * m.pcsa_m2)
        assert m.fmax_N == pytest.approx(table[m.id], abs=0.5)  # Table 4's rounded values


def test_missing_column_is_named(tmp_path):
    rows, cols = default_table()
    cols.remove("pcsa_mm2")
    for r in rows:
        del r["pcsa_mm2"]
    with pytest.raises(sd.InputError, match="pcsa_mm2"):
        sd.read_muscle_table(write_csv(tmp_path / "t.csv", rows, cols))


@pytest.mark.parametrize("col,value,match", [
    ("pcsa_mm2", "-3", "pcsa_mm2"), ("ins_x", "nan", "ins_x"), ("ins_y", "abc", "ins_y"),
    ("origin_body", "femur", "origin_body"), ("group", "cuff", "group"),
])
def test_bad_values_are_named(tmp_path, col, value, match):
    rows, cols = default_table()
    rows[3][col] = value
    with pytest.raises(sd.InputError, match=match):
        sd.read_muscle_table(write_csv(tmp_path / "t.csv", rows, cols))


def test_duplicate_id(tmp_path):
    rows, cols = default_table()
    rows[1]["id"] = rows[0]["id"]
    with pytest.raises(sd.InputError, match="duplicate"):
        sd.read_muscle_table(write_csv(tmp_path / "t.csv", rows, cols))


def test_missing_file():
    with pytest.raises(sd.InputError, match="muscle_table"):
        sd.read_muscle_table("/nonexistent/table.csv")


def test_unknown_muscle_id(anatomy):
    with pytest.raises(sd.InputError, match="XYZ"):
        anatomy.muscle("XYZ")
    with pytest.raises(sd.InputError, match="FOO"):
        anatomy.select("SSP1,FOO")
    assert [m.id for m in anatomy.select("SSP1, DEL3")] == ["SSP1", "DEL3"]


def test_required_columns_are_in_default_table():
    _, cols = default_table()
    assert set(REQUIRED_COLUMNS) <= set(cols)


# -- strict reading: plausible coordinates, real segments, readable text ------

def _one_line_error(path, match):
    with pytest.raises(sd.InputError, match=match) as err:
        sd.read_muscle_table(path)
    assert "\n" not in str(err.value)
    return str(err.value)


@pytest.mark.parametrize("col,value", [("org_x", "1e6"), ("org_z", "-3.5"), ("ins_y", "4")])
def test_implausible_coordinate_is_refused(tmp_path, col, value):
    rows, cols = default_table()
    rows[3][col] = value  # SSC2
    msg = _one_line_error(write_csv(tmp_path / "t.csv", rows, cols), f"row SSC2: column {col} .*{value}")
    assert "humerus lengths" in msg


def test_coordinate_bound_is_inclusive_and_plausible_tables_pass(tmp_path):
    from shoulder_drake.anatomy.muscles import COORDINATE_BOUND

    rows, cols = default_table()
    rows[3]["org_x"] = str(-COORDINATE_BOUND)
    assert sd.read_muscle_table(write_csv(tmp_path / "t.csv", rows, cols))[3].origin[0] == -COORDINATE_BOUND


@given(row=st.integers(0, 26), col=st.sampled_from(["ins_x", "ins_y", "ins_z", "org_x", "org_y", "org_z"]),
       value=st.floats(3.0, 1e12, exclude_min=True), sign=st.sampled_from([1.0, -1.0]))
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_far_coordinate_is_refused_naming_row_and_column(tmp_path, row, col, value, sign):
    rows, cols = default_table()
    rows[row][col] = repr(sign * value)
    with pytest.raises(sd.InputError) as err:
        sd.read_muscle_table(write_csv(tmp_path / "t.csv", rows, cols))
    assert f"row {rows[row]['id']}: column {col}" in str(err.value)


@pytest.mark.parametrize("offset", [0.0, 2e-4])
def test_insertion_on_origin_is_refused(tmp_path, offset):
    rows, cols = default_table()
    r = rows[3]
    r["ins_x"], r["ins_y"], r["ins_z"] = str(float(r["org_x"]) + offset), r["org_y"], r["org_z"]
    _one_line_error(write_csv(tmp_path / "t.csv", rows, cols), "row SSC2: columns ins_x..ins_z .* from org_x..org_z")


@pytest.mark.parametrize("value", ["0", "-3", "0.0"])
def test_non_positive_pcsa_names_row_column_value(tmp_path, value):
    rows, cols = default_table()
    rows[3]["pcsa_mm2"] = value
    _one_line_error(write_csv(tmp_path / "t.csv", rows, cols), f"row SSC2: column pcsa_mm2 .*'{value}'")


def test_duplicate_id_names_column_and_value(tmp_path):
    rows, cols = default_table()
    rows[1]["id"] = rows[0]["id"]
    _one_line_error(write_csv(tmp_path / "t.csv", rows, cols), "line 3: column id value 'SSP1' duplicates")


def test_non_utf8_table(tmp_path):
    rows, cols = default_table()
    p = write_csv(tmp_path / "t.csv", rows, cols)
    p.write_bytes(p.read_bytes().replace(b"Anterior supraspinatus", "Supraépineux".encode("latin-1")))
    _one_line_error(p, "not a UTF-8 CSV")
    p.write_bytes(bytes(range(256)) * 4)  # binary garbage
    _one_line_error(p, "not a UTF-8 CSV")


def test_utf8_with_byte_order_mark_is_read(tmp_path):
    rows, cols = default_table()
    p = write_csv(tmp_path / "t.csv", rows, cols)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert len(sd.read_muscle_table(p)) == 27


def test_short_row_is_an_input_error(tmp_path):
    rows, cols = default_table()
    p = write_csv(tmp_path / "t.csv", rows, cols)
    lines = p.read_text().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:5])  # SSC2 cut after its group
    p.write_text("\n".join(lines) + "\n")
    _one_line_error(p, "row SSC2: column ")


def test_select_uses_id_list(anatomy):
    assert [m.id for m in anatomy.select(["SSP1", " DEL3 ", "", "SSP1"])] == ["SSP1", "DEL3"]
    for bad in ("", " , ", []):
        with pytest.raises(sd.InputError, match="muscle_ids"):
            anatomy.select(bad)
    with pytest.raises(sd.InputError, match="muscle_ids"):
        anatomy.select(["SSP1", 3])


def test_segment_repr_is_short(anatomy):
    r = repr(anatomy.muscles[0])
    assert r.startswith("MuscleSegment(id='SSP1'") and "array(" not in r and len(r) < 800
    assert "MuscleRow(id='SSP1'" in repr(sd.read_muscle_table()[0])
