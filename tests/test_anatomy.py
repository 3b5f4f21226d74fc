"""Registration, head sphere, glenoid, wrapping regions and subject-specific input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import write_table
import trimesh

import shoulder_drake as sd
from shoulder_drake.anatomy.bones import REGION_ACROMION, REGION_CORACOID, REGION_WRAP, loop_subdivide
from shoulder_drake.anatomy.model import default_mesh_path
from shoulder_drake.anatomy.registration import fit_sphere


def test_sphere_fit_recovers_known_sphere():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(60, 3))
    d = d[d[:, 2] > 0]  # a cap, as on the humeral head
    d /= np.linalg.norm(d, axis=1)[:, None]
    c, r = np.array([0.01, -0.02, 0.005]), 0.024
    fit = fit_sphere(c + r * d + rng.normal(scale=1e-5, size=d.shape))
    assert np.allclose(fit.center, c, atol=5e-5)
    assert fit.radius == pytest.approx(r, abs=5e-5)


def test_head_sphere_and_joint_centre(anatomy):
    assert np.allclose(anatomy.head_center_m, 0.0)
    assert 0.020 < anatomy.head_radius_m < 0.026  # thesis: 24 mm; adult range
    # The articular vertices lie on the sphere about J's origin.
    v = anatomy.humerus.vertices
    r = np.linalg.norm(v, axis=1)
    near = np.abs(r - anatomy.head_radius_m) < 1.5e-3
    assert near.sum() >= 40


def test_registration_targets(anatomy):
    reg = anatomy.registration
    assert reg.humerus_rms_m <= 2e-3
    assert reg.scapula_rms_m <= 7e-3
    assert 0.8 < reg.scale < 1.2
    assert len(reg.residuals) == 24 + 20
    rms = np.sqrt(np.mean([r.distance_m ** 2 for r in reg.residuals if r.body == "humerus"]))
    assert rms == pytest.approx(reg.humerus_rms_m)


def test_rest_shaft_along_minus_z(anatomy):
    assert anatomy.registration.humerus_axis_tilt_rad < np.radians(1.5)
    v = anatomy.humerus.vertices
    assert v[:, 2].min() < -0.28  # the distal humerus hangs below the head
    assert np.all(np.abs(v[v[:, 2] < -0.25][:, :2].mean(0)) < 0.02)


def test_snapped_attachments_lie_on_their_bones(anatomy):
    for m in anatomy.muscles:
        if m.insertion_body == "humerus":
            _, d, _ = anatomy.humerus.closest(m.p_H_insertion[None])
            assert d[0] < 1e-9
            assert np.linalg.norm(m.p_H_insertion - m.p_H_insertion_table) == pytest.approx(m.insertion_snap_m)
        if m.origin_body == "scapula":
            _, d, _ = anatomy.scapula.closest(m.p_J_origin[None])
            assert d[0] < 1e-9
            assert np.linalg.norm(m.p_J_origin - m.p_J_origin_table) == pytest.approx(m.origin_snap_m)
        if m.origin_body in ("thorax", "clavicle"):
            assert m.origin_snap_m == 0.0
            assert np.allclose(m.p_J_origin, m.p_J_origin_table)


def test_attachments_land_on_the_right_landmarks(anatomy):
    sc = anatomy.scapula
    region = {m.id: int(sc.face_region[sc.closest(m.p_J_origin[None])[2][0]])
              for m in anatomy.muscles if m.origin_body == "scapula"}
    for mid in ("DEL2", "DEL3"):
        assert region[mid] == REGION_ACROMION, mid
    # DEL4 at the acromial angle, where the acromion meets the spine (the warped bone's region boundary).
    V, F = sc.refined_vertices, sc.refined_faces
    acromion = V[F[sc.face_region == REGION_ACROMION]].mean(1)
    assert np.linalg.norm(acromion - anatomy.muscle("DEL4").p_J_origin, axis=1).min() < 1e-3
    for mid in ("COR", "BICS"):
        assert region[mid] == REGION_CORACOID, mid
    for mid in ("SSP1", "SSP2", "ISP1", "ISP2", "ISP3", "SSC1", "SSC2", "SSC3", "TMAJ", "BICL", "TRI"):
        assert region[mid] == REGION_WRAP, mid
    # Rotator cuff insertions are proximal (tuberosities); deltoid on the deltoid tuberosity.
    for m in anatomy.muscles:
        if m.is_rotator_cuff:
            assert np.linalg.norm(m.p_H_insertion) < 0.035
        if m.muscle == "deltoid":
            assert -0.14 < m.p_H_insertion[2] < -0.10
    # Supraspinatus and infraspinatus fossae: posterior of the scapular plane, medial.
    for mid in ("SSP1", "ISP2"):
        o = anatomy.muscle(mid).p_J_origin
        assert o[0] < -0.05 and o[1] < -0.015


def test_glenoid_frame(anatomy):
    g = anatomy.glenoid
    R = g.R_JG
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert g.normal[0] > 0.8  # faces laterally, towards the head
    assert g.superior[2] > 0.9 and g.anterior[1] > 0.8
    assert np.allclose(g.center_m, -anatomy.head_radius_m * g.normal)
    assert np.linalg.norm(g.bone_center_m) == pytest.approx(anatomy.head_radius_m + 1.3e-3)
    assert 0.028 < g.height_m < 0.040 and 0.020 < g.width_m < 0.032
    assert g.height_m > g.width_m  # pear shape: taller than wide
    # The outline lies in the plane through the bone centre normal to n and surrounds the centre.
    assert np.allclose((g.rim_outline_m - g.bone_center_m) @ g.normal, 0.0, atol=1e-12)
    uv = g.outline_2d()
    assert uv[:, 0].min() < -0.01 < 0.01 < uv[:, 0].max()
    # The default scapula is warped so its bony glenoid lies at the cartilage-bone interface (the rigidly
    # registered mesh's was ~30 mm away: test_joint_geometry).
    assert g.mesh_offset_m == pytest.approx(anatomy.head_radius_m + g.clearance_m, abs=1e-3)


def test_excluded_regions_are_outside_for_wrapping(anatomy):
    sc = anatomy.scapula
    assert [r.name for r in sc.exclusions] == ["acromion", "coracoid"]
    for region, volume in zip((REGION_ACROMION, REGION_CORACOID), sc.exclusions):
        faces = sc.refined_faces[sc.face_region == region]
        tri = sc.refined_vertices[faces]
        tri = tri[volume.signed_distance(tri.mean(1)) < -1e-3]  # well inside the excluded volume
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1)[:, None]
        inner = tri.mean(1) - 3e-4 * n  # just under the surface
        sel = sc.winding_number(inner) > 0.5
        assert sel.mean() > 0.5
        assert not sc.contains(inner[sel]).any()
        assert sc.contains(inner[sel], wrapping_only=False).mean() > 0.95
        assert (sc.signed_distance(inner[sel]) > 0).all()
        assert (sc.signed_distance(inner[sel], wrapping_only=False) < 0).mean() > 0.95


def test_inside_outside(anatomy):
    hu = anatomy.humerus
    inside = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.15], [0.005, 0.0, -0.01]])
    outside = np.array([[0.1, 0.0, 0.0], [0.0, 0.05, -0.15], [0.0, 0.0, 0.05]])
    assert hu.contains(inside).all()
    assert not hu.contains(outside).any()
    sd_in = hu.signed_distance(inside)
    assert (sd_in < 0).all()
    assert hu.signed_distance(np.array([[0.0, 0.0, anatomy.head_radius_m + 0.01]]))[0] > 0.008


def test_refined_surface_is_close_and_smooth(anatomy):
    import igl

    for bone in (anatomy.humerus, anatomy.scapula):
        d2, _, _ = igl.point_mesh_squared_distance(bone.refined_vertices, bone.vertices, bone.faces)
        assert np.sqrt(d2).max() < 3e-3
        assert len(bone.refined_faces) == 16 * len(bone.faces)


def test_loop_subdivision_analytic():
    s = trimesh.creation.icosphere(2, radius=1.0)
    v, f = loop_subdivide(s.vertices, s.faces, 2)
    r = np.linalg.norm(v, axis=1)
    assert len(f) == 16 * len(s.faces)
    assert r.max() <= 1.0 + 1e-12 and r.min() > 0.97  # Loop's limit surface lies inside the control mesh


def test_loop_subdivision_is_affine_on_a_tilted_patch():
    """Every Loop rule is an affine combination (weights sum to 1), so a planar patch stays in its plane.

    The plane z = 0.3 x - 0.2 y + 0.7 does not pass through the origin: weights that did not sum
    to one would move points off it.  The patch has a boundary, so the crease rules are exercised.
    """
    from scipy.spatial import Delaunay

    xy = np.random.default_rng(0).uniform(-1.0, 1.0, size=(40, 2))
    V = np.c_[xy, 0.3 * xy[:, 0] - 0.2 * xy[:, 1] + 0.7]
    F = Delaunay(xy).simplices
    v2, f2 = loop_subdivide(V, F, 2)
    assert len(f2) == 16 * len(F)
    assert np.allclose(v2[:, 2], 0.3 * v2[:, 0] - 0.2 * v2[:, 1] + 0.7, atol=1e-12)
    assert np.ptp(v2[:, 0]) > 1.0  # not collapsed to a point


def test_loop_subdivision_rules_exactly():
    """Two triangles sharing an edge: interior, crease and corner rules of the docstring, by hand."""
    V = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0], [1.0, -1, 0.5]])  # a, b, c, d
    F = np.array([[0, 1, 2], [1, 0, 3]])  # edge (a, b) shared; c and d opposite it
    v2, f2 = loop_subdivide(V, F, 1)
    a, b, c, d = V
    assert len(v2) == 4 + 5 and len(f2) == 8  # vertices + one point per edge
    odd = {tuple(np.round(p, 12)) for p in v2[4:]}
    assert tuple(np.round(0.375 * (a + b) + 0.125 * (c + d), 12)) in odd  # interior edge
    for p, q in ((a, c), (b, c), (a, d), (b, d)):
        assert tuple(np.round(0.5 * (p + q), 12)) in odd  # crease edges: midpoints
    # a and b each lie on two crease edges: 3/4 v + 1/8 (p + q); c and d likewise.
    assert np.allclose(v2[0], 0.75 * a + 0.125 * (c + d))
    assert np.allclose(v2[1], 0.75 * b + 0.125 * (c + d))
    assert np.allclose(v2[2], 0.75 * c + 0.125 * (a + b))
    assert np.allclose(v2[3], 0.75 * d + 0.125 * (a + b))


def test_loop_subdivision_tolerates_non_manifold_edges():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # edge (0,1) shared by three faces
    v2, f2 = loop_subdivide(v, f, 2)
    assert np.all(np.isfinite(v2)) and len(f2) == 48
    assert np.abs(v2).max() <= 1.0 + 1e-12


# -- input errors -------------------------------------------------------------

def test_missing_mesh_names_argument(tmp_path):
    with pytest.raises(sd.InputError, match="humerus_mesh"):
        sd.load_anatomy(humerus_mesh=tmp_path / "nope.stl")


def test_degenerate_mesh(tmp_path):
    p = tmp_path / "tiny.stl"
    trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]]).export(p)
    with pytest.raises(sd.InputError, match="scapula_mesh.*degenerate"):
        sd.load_anatomy(scapula_mesh=p)


def test_mesh_in_millimetres_is_rejected(tmp_path):
    m = trimesh.load(default_mesh_path("humerus"))
    m.apply_scale(1000.0)
    p = tmp_path / "humerus_mm.stl"
    m.export(p)
    with pytest.raises(sd.InputError, match="metres"):
        sd.load_anatomy(humerus_mesh=p)


def test_bad_axes_matrix():
    with pytest.raises(sd.InputError, match="R_J_mesh"):
        sd.load_anatomy(R_J_mesh=np.diag([1.0, 1.0, -1.0]))


# -- subject-specific input ---------------------------------------------------

def test_subject_specific_meshes_in_other_axes_give_the_same_model(tmp_path, anatomy):
    """Meshes rotated and shifted into another frame, with that frame declared, register identically."""
    from scipy.spatial.transform import Rotation

    from shoulder_drake.anatomy.registration import DEFAULT_SCAPULA_JOINT_CENTER, R_J_OPENSIM

    Q = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix()
    t = np.array([0.05, -0.02, 0.1])
    paths = {}
    for bone in ("humerus", "scapula"):
        m = trimesh.load(default_mesh_path(bone))
        m.vertices = m.vertices @ Q.T + t
        paths[bone] = tmp_path / f"{bone}.stl"
        m.export(paths[bone])
    # New mesh coordinates p' = Q p + t, so J axes: R_J_OPENSIM Q^T; joint centre moves too.
    # The humerus mesh origin moved by t, which the head-sphere fit finds on its own.
    a2 = sd.load_anatomy(paths["humerus"], paths["scapula"], R_J_mesh=R_J_OPENSIM @ Q.T,
                         scapula_joint_center=Q @ DEFAULT_SCAPULA_JOINT_CENTER + t, warp_scapula=True)
    assert a2.identifier.startswith("custom@")
    assert a2.registration.humerus_rms_m == pytest.approx(anatomy.registration.humerus_rms_m, abs=2e-5)
    assert a2.registration.scapula_rms_m == pytest.approx(anatomy.registration.scapula_rms_m, abs=2e-5)
    for m1, m2 in zip(anatomy.muscles, a2.muscles):
        assert np.allclose(m1.p_J_origin, m2.p_J_origin, atol=5e-5), m1.id
        assert np.allclose(m1.p_H_insertion, m2.p_H_insertion, atol=5e-5), m1.id


def test_subject_specific_muscle_table(tmp_path, anatomy):
    import csv

    from shoulder_drake.anatomy.muscles import default_muscle_table_path

    with default_muscle_table_path().open() as fh:
        r = csv.DictReader(fh)
        rows, cols = [row for row in r if row["id"].startswith(("SSP", "DEL"))], r.fieldnames
    for row in rows:
        row["pcsa_mm2"] = str(2 * float(row["pcsa_mm2"]))
    p = tmp_path / "mine.csv"
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    a = sd.load_anatomy(muscle_table=p)
    assert a.muscle_ids == tuple(row["id"] for row in rows)
    assert a.muscle("DEL1").fmax_N == pytest.approx(2 * anatomy.muscle("DEL1").fmax_N)


def test_arrays_are_read_only(anatomy):
    with pytest.raises(ValueError):
        anatomy.muscles[0].p_J_origin[0] = 1.0
    with pytest.raises(ValueError):
        anatomy.scapula.refined_vertices[0, 0] = 1.0


def _arrays(obj, path="a", seen=None):
    """Every numpy array reachable from obj (dataclass fields, attributes, tuples, dicts), by path."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return {}
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return {path: obj}
    out = {}
    items = (enumerate(obj) if isinstance(obj, (tuple, list)) else obj.items() if isinstance(obj, dict)
             else vars(obj).items() if hasattr(obj, "__dict__") and not isinstance(obj, type) else ())
    for k, v in items:
        out.update(_arrays(v, f"{path}.{k}", seen))
    return out


def test_a_built_anatomy_is_read_back_from_the_disk_cache(monkeypatch, tmp_path, caplog):
    import logging

    from shoulder_drake.anatomy import model

    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    # The CLI's configure() (run in-process by other tests) stops the package logger propagating.
    monkeypatch.setattr(logging.getLogger("shoulder_drake"), "propagate", True)
    monkeypatch.setattr(model, "_CACHE", {})
    built = model.load_anatomy()  # the cache folder is empty: built, and written
    entries = list((tmp_path / "anatomy").glob("*.pkl"))
    assert len(entries) == 1
    monkeypatch.setattr(model, "_CACHE", {})
    real_build = model._build
    monkeypatch.setattr(model, "_build", lambda *a, **k: pytest.fail("built again, not read back"))
    again = model.load_anatomy()
    assert again is not built and again.identifier == built.identifier
    a, b = _arrays(built), _arrays(again)
    assert a.keys() == b.keys() and len(a) > 50
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not [k for k, v in b.items() if v.flags.writeable]  # read-only again, as built
    # A damaged entry is never trusted: warned about, built again and rewritten.
    entries[0].write_bytes(entries[0].read_bytes()[:-100])
    calls = []
    monkeypatch.setattr(model, "_build", lambda *a, **k: calls.append(1) or real_build(*a, **k))
    monkeypatch.setattr(model, "_CACHE", {})
    with caplog.at_level("WARNING", logger="shoulder_drake"):
        third = model.load_anatomy()
    assert calls == [1] and "damaged" in caplog.text and third.identifier == built.identifier
    monkeypatch.setattr(model, "_CACHE", {})
    assert model.load_anatomy().identifier == built.identifier and calls == [1]  # the rewritten entry reads


def test_built_anatomy_arrays_are_all_read_only(anatomy):
    assert not [k for k, v in _arrays(anatomy).items() if v.flags.writeable]


# -- registration quality gate ------------------------------------------------

def test_default_registration_passes_the_gate(anatomy):
    reg = anatomy.registration
    assert reg.problems == () and reg.gate_skipped is False
    assert anatomy.identifier == "default@935301ed5bac"


def test_misplaced_point_raises_registration_error_naming_it(tmp_path):
    from shoulder_drake.anatomy.registration import SCAPULA_RMS_LIMIT_M

    p = write_table(tmp_path / "t.csv", lambda rows: rows["SSC2"].update(org_x="2.5"))  # plausible, wrong place
    with pytest.raises(sd.errors.RegistrationError) as err:
        sd.load_anatomy(muscle_table=p)
    assert isinstance(err.value, sd.ModelError)
    msg = str(err.value)
    assert "SSC2 origin on scapula" in msg and " mm" in msg and "allow_poor_registration" in msg
    # Opting out loads it, and says so.
    a = sd.load_anatomy(muscle_table=p, allow_poor_registration=True)
    assert a.registration.gate_skipped is True
    assert a.registration.scapula_rms_m > SCAPULA_RMS_LIMIT_M
    assert any("scapula RMS" in s for s in a.registration.problems)
    assert a.registration.worst("scapula", 1)[0].id == "SSC2"
    with pytest.raises(sd.errors.RegistrationError):  # the opt-out is not cached for later callers
        sd.load_anatomy(muscle_table=p)


def test_insertion_next_to_origin_fails_the_humerus_gate(tmp_path):
    def edit(rows):
        r = rows["SSC2"]  # 0.002 humerus lengths (0.6 mm) from its origin: readable, but far off the humerus
        r["ins_x"], r["ins_y"], r["ins_z"] = str(float(r["org_x"]) + 0.002), r["org_y"], r["org_z"]

    with pytest.raises(sd.errors.RegistrationError, match=r"humerus RMS .* mm exceeds .*SSC2 insertion on humerus"):
        sd.load_anatomy(muscle_table=write_table(tmp_path / "t.csv", edit))


def test_table_in_other_units_fails_on_scale(tmp_path):
    def edit(rows):
        for r in rows.values():
            for c in ("ins_x", "ins_y", "ins_z", "org_x", "org_y", "org_z"):
                r[c] = str(3.0 * float(r[c]))  # as if normalised by a third of the humerus

    with pytest.raises(sd.errors.RegistrationError, match=r"scale 0\.3.* outside the plausible range \[0\.5, 2\]"):
        sd.load_anatomy(muscle_table=write_table(tmp_path / "t.csv", edit))


def test_gate_limits_analytically():
    from shoulder_drake.anatomy.registration import (
        HUMERUS_RMS_LIMIT_M, SCALE_RANGE, SCAPULA_RMS_LIMIT_M, PointResidual, registration_problems,
    )

    res = (PointResidual(id="A", kind="insertion", body="humerus", distance_m=0.004),
           PointResidual(id="B", kind="origin", body="scapula", distance_m=0.02))
    ok = registration_problems(1.0, HUMERUS_RMS_LIMIT_M, SCAPULA_RMS_LIMIT_M, res)
    assert ok == ()  # on the limits: accepted
    for scale in (-0.0, 0.0, -1.0, SCALE_RANGE[0] * 0.99, SCALE_RANGE[1] * 1.01, float("nan")):
        (msg,) = registration_problems(scale, 0.0, 0.0, res)
        assert "scale" in msg and "B origin on scapula 20.0 mm" in msg
    (msg,) = registration_problems(1.0, HUMERUS_RMS_LIMIT_M * 1.001, 0.0, res)
    assert msg.startswith("humerus RMS 3.00 mm") and "A insertion on humerus 4.0 mm" in msg and "B " not in msg
    assert len(registration_problems(1.0, float("nan"), 2 * SCAPULA_RMS_LIMIT_M, res)) == 2


def test_allow_poor_registration_must_be_a_bool():
    with pytest.raises(sd.InputError, match="allow_poor_registration.*'yes'"):
        sd.load_anatomy(allow_poor_registration="yes")
    with pytest.raises(sd.InputError, match="warp_scapula.*'yes'"):
        sd.load_anatomy(warp_scapula="yes")


# -- unreadable meshes --------------------------------------------------------

@pytest.mark.parametrize("content", [b"", bytes(np.random.default_rng(3).integers(0, 256, 97, dtype=np.uint8)),
                                     b"\x00" * 200, b"hello, not a mesh\n"])
def test_garbage_mesh_is_not_readable(tmp_path, monkeypatch, content):
    import sys

    # The reader must not depend on trimesh's optional encoding guesser.
    monkeypatch.setitem(sys.modules, "charset_normalizer", None)
    p = tmp_path / "junk.stl"
    p.write_bytes(content)
    with pytest.raises(sd.InputError, match=r"humerus_mesh file '.*junk\.stl' is not a readable mesh"):
        sd.load_anatomy(humerus_mesh=p)


def test_ascii_stl_is_read(tmp_path):
    from shoulder_drake.anatomy.bones import load_mesh

    p = tmp_path / "ascii.stl"
    p.write_bytes(trimesh.creation.icosphere(1, radius=0.02).export(file_type="stl_ascii").encode())
    assert len(load_mesh(p, "scapula_mesh").faces) == 80


# -- printing results ---------------------------------------------------------

def test_result_reprs_are_summaries(anatomy):
    from shoulder_drake.anatomy.registration import fit_sphere

    d = np.random.default_rng(0).normal(size=(50, 3))
    objects = [anatomy, anatomy.registration, anatomy.registration.residuals[0], anatomy.glenoid,
               anatomy.muscles[0], anatomy.humerus, anatomy.scapula.exclusions[0], fit_sphere(d)]
    for obj in objects:
        r = repr(obj)
        assert r.startswith(type(obj).__name__ + "(") and "\n" not in r and len(r) < 1500, r[:200]
    assert "residuals=<44 × PointResidual>" in repr(anatomy.registration)
    assert "muscles=<27 × MuscleSegment>" in repr(anatomy)


def test_results_are_frozen(anatomy):
    import dataclasses

    for obj in (anatomy, anatomy.registration, anatomy.glenoid, anatomy.muscles[0]):
        with pytest.raises(dataclasses.FrozenInstanceError):
            obj.identifier = "x"  # type: ignore[misc]
