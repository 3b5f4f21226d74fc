"""Muscle table reading and validation."""

from __future__ import annotations

import csv

import numpy as np
import pytest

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


def _write(tmp_path, rows, columns):
    p = tmp_path / "t.csv"
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    return p


def _default_rows():
    with default_muscle_table_path().open() as fh:
        r = csv.DictReader(fh)
        return list(r), list(r.fieldnames)


def test_missing_column_is_named(tmp_path):
    rows, cols = _default_rows()
    cols.remove("pcsa_mm2")
    for r in rows:
        del r["pcsa_mm2"]
    with pytest.raises(sd.InputError, match="pcsa_mm2"):
        sd.read_muscle_table(_write(tmp_path, rows, cols))


@pytest.mark.parametrize("col,value,match", [
    ("pcsa_mm2", "-3", "pcsa_mm2"), ("ins_x", "nan", "ins_x"), ("ins_y", "abc", "ins_y"),
    ("origin_body", "femur", "origin_body"), ("group", "cuff", "group"),
])
def test_bad_values_are_named(tmp_path, col, value, match):
    rows, cols = _default_rows()
    rows[3][col] = value
    with pytest.raises(sd.InputError, match=match):
        sd.read_muscle_table(_write(tmp_path, rows, cols))


def test_duplicate_id(tmp_path):
    rows, cols = _default_rows()
    rows[1]["id"] = rows[0]["id"]
    with pytest.raises(sd.InputError, match="duplicate"):
        sd.read_muscle_table(_write(tmp_path, rows, cols))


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
    _, cols = _default_rows()
    assert set(REQUIRED_COLUMNS) <= set(cols)
