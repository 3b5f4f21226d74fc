"""The SDFormat model parses in Drake and matches the registered anatomy."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from shoulder_drake.anatomy.sdf_model import sdf_text
from shoulder_drake.resources import find_resource, sdf_dir


def test_committed_sdf_matches_registration(anatomy):
    assert find_resource("shoulder.sdf").read_text() == sdf_text(anatomy), \
        "sdf/shoulder.sdf is stale: run python -m shoulder_drake.anatomy.sdf_model"


def test_drake_parses_and_finalizes(anatomy):
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().Add("shoulder_drake", str(sdf_dir()))
    parser.AddModels(str(find_resource("shoulder.sdf")))
    plant.Finalize()
    humerus = plant.GetBodyByName("humerus")
    assert plant.num_positions() == 7 and plant.num_velocities() == 6
    assert humerus.is_floating_base_body()
    ctx = plant.CreateDefaultContext()
    X = plant.EvalBodyPoseInWorld(ctx, humerus)
    assert np.allclose(X.GetAsMatrix4(), RigidTransform().GetAsMatrix4())  # H = J at rest
    assert plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("scapula")).IsExactlyIdentity()
