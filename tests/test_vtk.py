"""VTK exports (issue 16): files read back with meshio hold what the in-memory results hold."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.cli import main

meshio = pytest.importorskip("meshio")

from shoulder_drake.interop.vtk import PARTS, export_study_vtk, pose_frame, write_frame  # noqa: E402


@pytest.fixture(scope="module")
def study(anatomy):
    return sd.elevation_study(anatomy, np.radians([0.0, 40.0]), ("sum-stress2", "min-max-stress"),
                              disable="supraspinatus")


def _segments_of(mesh):
    return mesh.point_data["segment"]


def _force_N(c) -> np.ndarray:
    """The pressure of a contact file integrated over its triangles (vertex mean x area vector), N."""
    P, V, T = c.point_data["pressure_Pa"], c.points, c.cells_dict["triangle"]
    n = 0.5 * np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    return (P[T].mean(axis=1)[:, None] * n).sum(axis=0)


def test_muscles_are_polylines_with_force_and_activation(anatomy, study, tmp_path):
    k = 1  # sum-stress2 at 40 deg
    paths, sol = study.paths[1], study.solutions[k]
    frame = pose_frame(anatomy, paths, forces_N=sol.forces_N)
    files = write_frame(frame, anatomy, tmp_path)
    m = meshio.read(files["muscles"])
    seg = _segments_of(m)
    assert len(m.points) == sum(len(p.points) for p in paths.paths)
    lines = m.cells_dict["line"]
    # Every line joins consecutive nodes of one segment: a polyline per segment, no jumps between them.
    assert np.all(lines[:, 1] == lines[:, 0] + 1) and np.all(seg[lines[:, 0]] == seg[lines[:, 1]])
    assert len(lines) == sum(len(p.points) - 1 for p in paths.paths)
    for j, p in enumerate(paths.paths):
        on = seg == j
        assert np.allclose(m.points[on], p.points, rtol=0, atol=1e-15)
        # The polyline's length is the path's length.
        assert np.linalg.norm(np.diff(m.points[on], axis=0), axis=1).sum() == pytest.approx(p.length_m, rel=1e-9)
        assert np.all(m.point_data["force_N"][on] == sol.forces_N[j])
        assert np.allclose(m.point_data["activation"][on], sol.forces_N[j] / anatomy.muscle(p.id).fmax_N)
    with open(tmp_path / "segments.csv", encoding="utf-8") as fh:
        assert fh.read().splitlines()[1].startswith("0,SSP1,")


def test_bones_and_contact_pressure(anatomy, study, tmp_path):
    k, eq = 1, study.equilibria[1]
    cp = study.contact_plant
    R = study.paths[1].pose.R_JH
    cp.set_pose(R, eq.translation_J_m)
    surfaces = cp.pressure_surfaces()
    frame = pose_frame(anatomy, study.paths[1], forces_N=study.solutions[k].forces_N,
                       translation_J_m=eq.translation_J_m, surfaces=surfaces)
    files = write_frame(frame, anatomy, tmp_path)
    h = meshio.read(files["humerus"])
    assert np.allclose(h.points, anatomy.humerus.vertices @ R.T + eq.translation_J_m, atol=1e-15)
    assert np.array_equal(h.cells_dict["triangle"], anatomy.humerus.faces)
    s = meshio.read(files["scapula"])
    assert np.allclose(s.points, anatomy.scapula.vertices, atol=1e-15)
    c = meshio.read(files["contact"])
    assert np.array_equal(c.point_data["pressure_Pa"], np.concatenate([x.pressure_Pa for x in surfaces]))
    assert np.array_equal(c.points, np.vstack([x.vertices_J_m for x in surfaces]))
    # Physical identity: the pressure integrated over the written triangles is the contact force.
    F = _force_N(c)
    assert np.linalg.norm(F - eq.contact_force_J_N) <= 0.02 * np.linalg.norm(eq.contact_force_J_N)
    assert set(c.cell_data["surface"][0]) <= {0, 1}


def test_study_series_pvd(anatomy, study, tmp_path):
    out = tmp_path / "series"
    pvds = export_study_vtk(study, anatomy, str(out))
    assert [p.name for p in pvds] == ["sum-stress2.pvd", "min-max-stress.pvd"]
    for pvd in pvds:
        method = pvd.stem
        rows = study.method_rows(method)
        sets = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
        times = sorted({float(d.get("timestep")) for d in sets})
        assert times == pytest.approx([r.elevation_deg for r in rows])
        for d in sets:
            assert (out / d.get("file")).is_file(), d.get("file")
            assert PARTS[int(d.get("part"))] in d.get("file")
        for k, r in enumerate(rows):  # each pose's muscle file carries that row's forces
            m = meshio.read(out / method / f"muscles_{k:03d}.vtu")
            seg = _segments_of(m)
            got = np.array([m.point_data["force_N"][seg == j][0] for j in range(len(study.ids))])
            assert np.array_equal(got, r.forces_N)
            assert got[0] == got[1] == 0.0  # the supraspinatus named as a muscle: disabled
            eq = study.equilibria[study.rows.index(r)]
            contact = out / method / f"contact_{k:03d}.vtu"
            if not eq.seated:  # no seat, no contact surface: the part is left out of the series
                assert not contact.exists()
                continue
            c = meshio.read(contact)
            assert np.linalg.norm(_force_N(c) - eq.contact_force_J_N) <= 0.02 * eq.contact_force_N


def test_cli_vtk_flags(tmp_path, capsys):
    assert main(["paths", "--elevation-deg", "30", "--vtk", str(tmp_path / "p"), "--json"]) == 0
    capsys.readouterr()
    m = meshio.read(tmp_path / "p" / "muscles.vtu")
    assert "force_N" not in m.point_data and len(set(m.point_data["segment"])) == 27
    assert main(["equilibrium", "--elevation-deg", "30", "--method", "sum-stress2", "--vtk", str(tmp_path / "e"),
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    c = meshio.read(tmp_path / "e" / "contact.vtu")
    assert np.linalg.norm(_force_N(c)) == pytest.approx(d["contact_force_N"], rel=0.02)
    m = meshio.read(tmp_path / "e" / "muscles.vtu")
    assert m.point_data["force_N"].max() > 0
    assert main(["elevation", "--out", str(tmp_path / "s"), "--methods", "sum-stress2", "--elevations-deg", "0", "10",
                 "10", "--vtk", str(tmp_path / "sv"), "--quiet"]) == 0
    sv = tmp_path / "sv"
    assert (sv / "sum-stress2.pvd").is_file() and (sv / "sum-stress2" / "muscles_001.vtu").is_file()
    # A --vtk folder that cannot work is refused before any work (exit 2, one line).
    (tmp_path / "file").write_text("x")
    assert main(["paths", "--vtk", str(tmp_path / "file")]) == 2
    assert "--vtk" in capsys.readouterr().err
