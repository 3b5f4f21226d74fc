"""The integrated elevation study (work in progress for issue 6): pipeline smoke test with real numbers."""

from __future__ import annotations

import numpy as np
import pytest

import shoulder_drake as sd


def test_elevation_study_pipeline(tmp_path):
    pytest.importorskip("pydrake")
    from shoulder_drake.studies import elevation

    a = sd.load_anatomy()
    st = elevation(a, np.radians([10.0, 20.0]), methods=("asfe", "sum-stress2"), progress=False)
    assert len(st.rows) == 4 and len(st.stability_limits) == 8
    for r in st.rows:
        assert r.force_status in ("converged", "optimal")
        assert r.equilibrium_status == "converged"
        assert r.joint_reaction_N > 100 and r.stable
        assert abs(r.translation_superior_mm) < 1.0
    paths = st.write(tmp_path)
    text = paths[0].read_text()
    assert a.identifier in text and "force_SSP1_N" in text and sd.__version__ in text
