"""Contact stage (in progress): articular meshes and the hydroelastic plant."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.contact import ArticularParameters, build_articular, foundation_modulus


def test_foundation_modulus():
    assert foundation_modulus(10e6, 0.4) == pytest.approx(10e6 * 0.6 / (1.4 * 0.2))
    assert foundation_modulus(1.0, 0.0) == pytest.approx(1.0)


def test_articular_meshes_are_valid(anatomy):
    m = build_articular(anatomy.glenoid, anatomy.head_radius_m)
    for mesh, t in ((m.cartilage, m.params.cartilage_thickness_m), (m.labrum, m.params.labrum_thickness_m)):
        V, T = mesh.vertices, mesh.tets
        a, b, c, d = (V[T[:, k]] for k in range(4))
        assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) > 0).all()
        r = np.linalg.norm(V - m.socket_center_m, axis=1)
        assert r.min() == pytest.approx(m.socket_radius_m - (m.params.labrum_height_m if mesh is m.labrum else 0),
                                        abs=1e-9)
        assert r.max() == pytest.approx(m.socket_radius_m + t, abs=1e-9)
        assert len(np.unique(np.round(r, 9))) >= 3  # interior layers exist
    # The articular surface touches the head at the glenoid centre only (conformity mismatch).
    assert np.linalg.norm(m.socket_center_m + m.socket_radius_m * -m.normal) == pytest.approx(anatomy.head_radius_m)


def test_no_labrum_and_defect_remove_material(anatomy):
    full = build_articular(anatomy.glenoid, anatomy.head_radius_m)
    assert build_articular(anatomy.glenoid, anatomy.head_radius_m, ArticularParameters(labrum=False)).labrum is None
    gap = build_articular(anatomy.glenoid, anatomy.head_radius_m, ArticularParameters(labrum_gap_deg=(45, 135)))
    assert len(gap.labrum.tets) < len(full.labrum.tets)
    defect = build_articular(anatomy.glenoid, anatomy.head_radius_m,
                             ArticularParameters(defect_half_width_deg=30, defect_depth_m=4e-3))
    assert len(defect.cartilage.tets) < len(full.cartilage.tets)


def test_plant_contact_force_pushes_the_head_out(anatomy):
    pytest.importorskip("pydrake")
    from shoulder_drake.contact.plant import build_plant

    cp = build_plant(anatomy)
    n = cp.articular.normal
    forces = []
    for depth in (0.02e-3, 0.05e-3, 0.1e-3):
        cp.set_pose(np.eye(3), -depth * n)
        F, _ = cp.contact()
        forces.append(F @ n)
        assert np.linalg.norm(F - (F @ n) * n) < 0.35 * (F @ n)  # mostly along the normal
    assert 0 < forces[0] < forces[1] < forces[2]
    cp.set_pose(np.eye(3), 2e-3 * n)  # pulled off the glenoid
    F, infos = cp.contact()
    assert np.allclose(F, 0.0) and not infos
