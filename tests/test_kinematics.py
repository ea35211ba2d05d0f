"""The Rust core's chain kinematics (rust/src/kinematics.rs) against Pinocchio's
forwardKinematics, for every joint type a chain may hold."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import robots
from dangerfield.control import DangerFieldController


def every_joint_type():
    """A chain of revolute (aligned and not), continuous (aligned and not),
    universal, spherical and spherical ZYX joints, each with a random placement."""
    rng = np.random.default_rng(3)
    model = pin.Model()
    joints = [
        pin.JointModelRX(),
        pin.JointModelRevoluteUnaligned(np.array([0.6, 0.8, 0.0])),
        pin.JointModelRUBY(),
        pin.JointModelRevoluteUnboundedUnaligned(),
        pin.JointModelUniversal(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
        pin.JointModelSphericalZYX(),
        pin.JointModelSpherical(),
        pin.JointModelRZ(),
    ]
    parent = 0
    for i, j in enumerate(joints):
        M = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
        parent = model.addJoint(parent, j, M, f"j{i}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(
        pin.Frame(
            "tip", parent, 0, pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3])), pin.FrameType.OP_FRAME
        )
    )
    return model


@pytest.mark.parametrize("name", ("puma560", "panda", "ur5", "every joint type"))
def test_chain_points_match_pinocchio_1e_12(name):
    if name == "every joint type":
        robot = robots.Robot(every_joint_type(), "tip", tool_offset=[0.05, 0.0, 0.1])
    else:
        robot = robots.load(name)
    ctrl = DangerFieldController(robot)
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = pin.integrate(robot.model, robot.q_home, rng.normal(size=robot.nv) * 2.0)
        ours = ctrl._core.chain_points(q)
        theirs = robot.segment_points(q)
        np.testing.assert_allclose(ours, theirs, atol=1e-12, rtol=0)
