"""The Rust core's chain kinematics (rust/src/kinematics.rs) against Pinocchio's
forwardKinematics, for every joint type a chain may hold."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import _core, robots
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


@pytest.mark.parametrize("name", ("puma560", "panda", "ur5", "every joint type"))
def test_chain_motion_of_many_states_matches_pinocchio_1e_12(name):
    """ChainKinematics.motion (the planner's kinematics): the chain points and
    their velocities against Robot.segments (Pinocchio's kinematics)."""
    if name == "every joint type":
        robot = robots.Robot(every_joint_type(), "tip", tool_offset=[0.05, 0.0, 0.1])
    else:
        robot = robots.load(name)
    core = _core.ChainKinematics(*robot.chain_description(), robot.nq, robot.nv)
    rng = np.random.default_rng(1)
    steps = rng.normal(size=(50, robot.nv)) * 2.0
    Q = np.array([pin.integrate(robot.model, robot.q_home, step) for step in steps])
    dQ = rng.normal(size=(50, robot.nv)) * 1.5
    pos, vel = core.motion(Q, dQ)
    assert pos.shape == vel.shape == (50, robot.n_segments + 1, 3)
    # The positions-only call (the planner's validity checks) gives the same bits.
    for k in range(0, 50, 7):
        np.testing.assert_array_equal(core.positions(Q[k]), pos[k])
    for k in range(50):
        r_a, v_a, r_b, v_b = robot.segments(Q[k], dQ[k])
        np.testing.assert_allclose(pos[k], np.vstack([r_a, r_b[-1:]]), atol=1e-12, rtol=0)
        np.testing.assert_allclose(vel[k], np.vstack([v_a, v_b[-1:]]), atol=1e-12, rtol=0)


def test_chain_motion_rejects_bad_states():
    robot = robots.load("panda")
    core = _core.ChainKinematics(*robot.chain_description(), robot.nq, robot.nv)
    q = np.tile(robot.q_home, (2, 1))
    with pytest.raises(ValueError, match=r"q must have shape \(2, 7\)"):
        core.motion(q[:, :6], np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"dq must have shape \(2, 7\)"):
        core.motion(q, np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        core.positions(q[0, :6])
    q[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"q must be finite, got nan at index \(1, 3\)"):
        core.motion(q, np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"q must be finite, got nan at index \(3,\)"):
        core.positions(q[1])
    with pytest.raises(ValueError, match=r"q must be finite, got nan at index \(3,\)"):
        core.jacobian(q[1], np.zeros(7))
    dq = np.zeros((2, 7))
    dq[0, 6] = np.inf
    with pytest.raises(ValueError, match=r"dq must be finite, got inf at index \(0, 6\)"):
        core.motion(q[[0, 0]], dq)
    with pytest.raises(ValueError, match=r"dq must be finite, got inf at index \(6,\)"):
        core.jacobian(q[0], dq[0])


@pytest.mark.parametrize("name", ("puma560", "panda", "ur5", "every joint type"))
def test_chain_jacobian_and_tool_bias_match_pinocchio_1e_12(name):
    """ChainKinematics.jacobian (the controller's step): the world-frame joint
    Jacobian against computeJointJacobians' data.J and J̇q̇ of the tool point
    against getFrameClassicalAcceleration at q̈ = 0 (LOCAL_WORLD_ALIGNED)."""
    if name == "every joint type":
        robot = robots.Robot(every_joint_type(), "tip", tool_offset=[0.05, 0.0, 0.1])
    else:
        robot = robots.load(name)
    ctrl = DangerFieldController(robot)  # its model has a frame at the tool point
    model, data, frame = ctrl.model, ctrl.model.createData(), ctrl.tool_frame
    core = _core.ChainKinematics(*robot.chain_description(), robot.nq, robot.nv)
    on_path = np.zeros(robot.nv, dtype=bool)
    for j in model.supports[model.frames[frame].parentJoint][1:]:
        on_path[model.joints[j].idx_v : model.joints[j].idx_v + model.joints[j].nv] = True
    rng = np.random.default_rng(2)
    worst_bias = 0.0
    for _ in range(100):
        q = pin.integrate(robot.model, robot.q_home, rng.normal(size=robot.nv) * 2.0)
        dq = rng.normal(size=robot.nv) * 2.0
        J, bias = core.jacobian(q, dq)
        pin.forwardKinematics(model, data, q, dq, np.zeros(robot.nv))
        pin.computeJointJacobians(model, data, q)
        theirs = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J[:, on_path], data.J[:, on_path], atol=1e-12, rtol=0)
        assert not J[:, ~on_path].any()
        np.testing.assert_allclose(bias, theirs.linear, atol=1e-12, rtol=0)
        worst_bias = max(worst_bias, float(np.abs(theirs.linear).max()))
    assert worst_bias > 1.0  # the bias was exercised, not zero by accident


def test_step_on_its_own_kinematics_matches_the_step_fed_by_pinocchio():
    """The controller's step takes the joint Jacobian and J̇q̇ along the chain;
    fed Pinocchio's instead (the binding accepts both) the torques agree to 1e-12."""
    from dangerfield.obstacles import Obstacles

    robot = robots.load("panda")
    rng = np.random.default_rng(4)
    obstacles = Obstacles.spheres(
        [[0.4, 0.2, 0.5], [0.3, -0.3, 0.6]], 0.05, v=[[-0.3, 0, 0], [0, 0.2, 0]]
    )
    kw = dict(thresholds=5.0, k_F=0.3, switch="ramp", posture_gain=2.0)
    ours, fed = DangerFieldController(robot, **kw), DangerFieldController(robot, **kw)
    model, data = fed.model, fed.data
    for _ in range(30):
        q = robot.q_home + 0.3 * rng.normal(size=robot.nq)
        dq = rng.normal(size=robot.nv)
        tau = ours.torque(q, dq, obstacles)
        M = pin.crba(model, data, q)
        nle = pin.nonLinearEffects(model, data, q, dq)
        pin.forwardKinematics(model, data, q, dq, np.zeros(robot.nv))
        bias = pin.getFrameClassicalAcceleration(
            model, data, fed.tool_frame, pin.LOCAL_WORLD_ALIGNED
        )
        pin.computeJointJacobians(model, data)
        posture = pin.difference(model, fed.q_rest, q)
        out = fed._core.step(
            q,
            dq,
            M,
            nle,
            data.J,
            bias.linear.copy(),
            posture,
            obstacles.rows,
            None,
            None,
            None,
            None,
        )
        np.testing.assert_allclose(tau, out[0], atol=1e-12 * max(1.0, np.abs(tau).max()), rtol=0)
