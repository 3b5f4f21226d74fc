"""OpenSim interop (issue 16): anatomy_from_osim on a model the test builds, .sto round trips."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.errors import InputError, RegistrationError

osim = pytest.importorskip("opensim")
osim.Logger.removeFileSink()  # OpenSim would log into ./opensim.log (the package does the same on import)

from shoulder_drake.interop.opensim import AXES, POSE_COLUMNS, anatomy_from_osim, export_opensim, read_sto  # noqa: E402

#: OpenSim muscle name -> our segment id; the test model's three path actuators.
MAPPING = {"supraspinatus_a": "SSP1", "deltoid_mid": "DEL3", "infraspinatus_s": "ISP1"}


def _rot(rx, ry, rz):
    """Body-fixed X-Y-Z rotation (OpenSim's joint-frame orientation convention): Rx Ry Rz."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rx @ Ry @ Rz


def _transform(R, p):
    return osim.Transform(osim.Rotation(osim.Mat33(*np.asarray(R).ravel().tolist())), osim.Vec3(*p))


@pytest.fixture(scope="module")
def test_model(tmp_path_factory):
    """Two bodies (scapula welded, humerus on a ball joint), three path actuators, meshes on disk.

    The bones are the packaged meshes; the scapula's is stored in mm with ``scale_factors``
    0.001, on an offset frame that is turned and shifted, and the joint's parent frame is
    turned too, so every frame on the way counts.  The attachments are those of the default
    anatomy's rigid fit (the packaged scapula unwarped, as the model's bone is), carried into
    the bodies' frames (so they lie on the bones).
    """
    import trimesh

    anatomy = sd.load_anatomy(warp_scapula=False)

    from shoulder_drake.anatomy.model import default_mesh_path
    from shoulder_drake.anatomy.registration import DEFAULT_SCAPULA_JOINT_CENTER, R_J_OPENSIM

    folder = tmp_path_factory.mktemp("osim")
    (folder / "Geometry").mkdir()
    shutil.copy(default_mesh_path("humerus"), folder / "Geometry" / "humerus.stl")
    reg = anatomy.registration
    c_def = DEFAULT_SCAPULA_JOINT_CENTER
    R_p, c_S = _rot(0.2, -0.3, 0.4), np.array([0.01, -0.02, 0.03])   # the joint's parent frame in the scapula
    R_g, p_g = _rot(-0.5, 0.1, 0.7), np.array([0.004, 0.002, -0.006])  # the scapula geometry's frame
    s = trimesh.load(default_mesh_path("scapula"), force="mesh")
    V_H = s.vertices - c_def                         # scapula in the humerus frame at the default pose
    V_S = V_H @ R_p.T + c_S
    V_G = (V_S - p_g) @ R_g                          # = R_g.T @ (V_S - p_g)
    trimesh.Trimesh(V_G * 1e3, s.faces, process=False).export(folder / "scap_mm.stl")

    m = osim.Model()
    m.setName("two_body_shoulder")
    S = osim.Body("scapula", 0.5, osim.Vec3(0), osim.Inertia(1e-3))
    H = osim.Body("humerus", 2.0, osim.Vec3(0), osim.Inertia(1e-2))
    m.addBody(S)
    m.addBody(H)
    m.addJoint(osim.WeldJoint("ground_scapula", m.getGround(), osim.Vec3(0.1, 1.2, 0.2), osim.Vec3(0.1, 0, 0), S,
                              osim.Vec3(0), osim.Vec3(0)))
    m.addJoint(osim.BallJoint("shoulder", S, osim.Vec3(*c_S), osim.Vec3(0.2, -0.3, 0.4), H, osim.Vec3(0),
                              osim.Vec3(0)))
    geom = osim.PhysicalOffsetFrame("scapula_geometry", S, _transform(R_g, p_g))
    S.addComponent(geom)
    mesh = osim.Mesh("scap_mm.stl")
    mesh.set_scale_factors(osim.Vec3(1e-3))
    geom.attachGeometry(mesh)
    H.attachGeometry(osim.Mesh("humerus.stl"))
    expected = {}
    for name, seg in MAPPING.items():
        ms = anatomy.muscle(seg)
        ins_H = reg.R_JH_mesh.T @ ms.p_H_insertion + reg.p_mesh_head_center
        org_H = reg.R_J_scapula_mesh.T @ ms.p_J_origin + reg.p_scapula_mesh_joint_center - c_def
        pa = osim.PathActuator()
        pa.setName(name)
        pa.setOptimalForce(ms.fmax_N)
        pa.addNewPathPoint(f"{name}_origin", S, osim.Vec3(*(R_p @ org_H + c_S)))
        if seg == "DEL3":  # a via point on the humerus: only the last point is the insertion
            pa.addNewPathPoint(f"{name}_via", H, osim.Vec3(*(0.5 * (ins_H + org_H) + [0.0, 0.0, 0.02])))
        pa.addNewPathPoint(f"{name}_insertion", H, osim.Vec3(*ins_H))
        m.addForce(pa)
        expected[seg] = (ins_H, org_H)
    m.finalizeConnections()
    m.initSystem()
    path = folder / "two_body_shoulder.osim"
    m.printToXML(str(path))
    return path, folder, expected, R_J_OPENSIM


def test_anatomy_from_osim_gives_the_attachments_to_1e_9_m(test_model):
    path, folder, expected, R = test_model
    a = anatomy_from_osim(path, MAPPING, geometry_dirs=[folder])
    reg = a.registration
    assert a.muscle_ids == ("SSP1", "DEL3", "ISP1") and a.identifier.startswith("two_body_shoulder@")
    # The joint centre read from the model: the humerus's joint frame origin.
    assert np.allclose(reg.p_scapula_mesh_joint_center, 0.0, atol=1e-15)
    for seg, (ins_H, org_H) in expected.items():
        ms = a.muscle(seg)
        ins_back = R.T @ (ms.p_H_insertion_table / reg.scale) + reg.p_mesh_head_center
        org_back = R.T @ (ms.p_J_origin_table / reg.scale) + reg.p_scapula_mesh_joint_center
        assert np.abs(ins_back - ins_H).max() < 1e-9, seg
        assert np.abs(org_back - org_H).max() < 1e-9, seg
        assert ms.insertion_body == "humerus" and ms.origin_body == "scapula"
    # Through the same gate as any subject model: points on the bones fit (scale ~1, RMS well inside).
    assert abs(reg.scale - 1.0) < 0.02 and reg.humerus_rms_m < 1e-3 and reg.scapula_rms_m < 2e-3
    assert not reg.gate_skipped and not reg.problems
    # The known ids keep our table's PCSA; the bones are the model's (same vertex count as the files).
    assert a.muscle("SSP1").pcsa_m2 == pytest.approx(260e-6)
    assert len(a.scapula.vertices) == len(sd.load_anatomy().scapula.vertices)


def test_anatomy_from_osim_refuses_what_it_cannot_use(test_model, tmp_path):
    path, folder, _, _ = test_model
    with pytest.raises(InputError, match="'no_such_muscle'.*supraspinatus_a"):
        anatomy_from_osim(path, {"no_such_muscle": "SSP1"}, geometry_dirs=[folder])
    with pytest.raises(InputError, match="humerus_body.*'arm'"):
        anatomy_from_osim(path, MAPPING, geometry_dirs=[folder], humerus_body="arm")
    with pytest.raises(InputError, match="geometry file .* not found"):  # the meshes are in `folder` only
        lone = tmp_path / "lone.osim"
        shutil.copy(path, lone)
        anatomy_from_osim(lone, MAPPING)
    with pytest.raises(InputError, match="path: OpenSim model file does not exist"):
        anatomy_from_osim(tmp_path / "missing.osim", MAPPING)


def test_anatomy_from_osim_goes_through_the_registration_gate(test_model, tmp_path):
    """Attachments 25 mm off the bones are refused, as for any subject table."""
    path, folder, _, _ = test_model
    text = path.read_text()
    m = osim.Model(str(path))
    for name in MAPPING:
        pa = osim.PathActuator.safeDownCast(m.getForceSet().get(name))
        pps = osim.GeometryPath.safeDownCast(pa.updPath()).updPathPointSet()
        for k in range(pps.getSize()):
            pp = osim.PathPoint.safeDownCast(pps.get(k))
            loc = pp.get_location()
            pp.set_location(osim.Vec3(loc.get(0) + 0.025, loc.get(1) - 0.025, loc.get(2) + 0.025))
    bad = folder / "shifted.osim"
    m.printToXML(str(bad))
    assert bad.read_text() != text
    with pytest.raises(RegistrationError, match="poor registration"):
        anatomy_from_osim(bad, MAPPING, geometry_dirs=[folder])


def test_sto_round_trip_of_lengths_and_moment_arms(anatomy, tmp_path):
    """Issue 16: the default anatomy, 0-120 deg, exported to .sto and read back by opensim: same numbers.

    OpenSim writes 16 significant digits, so "same" is to 1e-15 relative (the file's precision).
    """
    same = lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)  # noqa: E731
    poses = [sd.Pose.from_degrees(0, e, 0) for e in range(0, 121, 5)]
    sweep = sd.wrap_many(anatomy, poses)
    files = export_opensim(str(tmp_path / "sto"), anatomy, paths=sweep)
    assert [f.name for f in files] == ["lengths.sto"] + [f"moment_arms_{a}.sto" for a in AXES]
    time, cols, meta = read_sto(files[0])
    assert meta["inDegrees"] == "no" and meta["units"] == "m" and meta["anatomy"] == anatomy.identifier
    assert np.array_equal(time, np.arange(len(poses)))
    same(cols["elevation"], [p.elevation for p in poses])
    assert np.array_equal(cols["plane_of_elevation"], np.zeros(len(poses)))
    assert list(cols)[:3] == list(POSE_COLUMNS) and list(cols)[3:] == list(anatomy.muscle_ids)
    for i in anatomy.muscle_ids:
        same(cols[i], [mp[i].length_m for mp in sweep])
    for a, axis in enumerate(AXES):
        _, cols, meta = read_sto(tmp_path / "sto" / f"moment_arms_{axis}.sto")
        for i in anatomy.muscle_ids:
            same(cols[i], [mp[i].moment_arms_m[a] for mp in sweep])
    # OpenSim's own reader of the file (not our helper) sees the same table.
    t = osim.TimeSeriesTable(str(files[0]))
    assert t.getNumRows() == len(poses) and t.getNumColumns() == 3 + len(anatomy.muscle_ids)


def test_sto_forces_of_a_study(anatomy, tmp_path):
    st = sd.elevation_study(anatomy, np.radians([0.0, 30.0]), "sum-stress2")
    files = export_opensim(tmp_path / "sto", anatomy, study=st)
    assert [f.name for f in files][-2:] == ["forces_sum-stress2.sto", "activations_sum-stress2.sto"]
    _, cols, meta = read_sto(files[-2])
    assert meta["units"] == "N" and meta["method"] == "sum-stress2" and meta["force_status"] == "solved solved"
    for k, r in enumerate(st.rows):
        np.testing.assert_allclose([cols[i][k] for i in st.ids], r.forces_N, rtol=1e-15, atol=0)
    _, act, _ = read_sto(files[-1])
    fmax = dict(zip(st.ids, st.fmax_N))
    assert act["SSP1"][1] == pytest.approx(st.rows[1].forces_N[0] / fmax["SSP1"], rel=1e-15)


def test_cli_export_opensim(tmp_path, capsys):
    import json

    from shoulder_drake.cli import main

    out = tmp_path / "cli"
    assert main(["export-opensim", "--out", str(out), "--elevations-deg", "0", "20", "10", "--no-forces",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert sorted(p.rsplit("/", 1)[1] for p in d["files"]) == sorted(
        ["lengths.sto"] + [f"moment_arms_{a}.sto" for a in AXES])
    time, cols, _ = read_sto(out / "lengths.sto")
    assert np.allclose(np.degrees(cols["elevation"]), [0, 10, 20])
    assert main(["export-opensim", "--out", str(tmp_path / "bad"), "--elevations-deg", "0", "200", "10"]) == 2
    assert "elevation" in capsys.readouterr().err
