"""The Rust core's rigid-body dynamics and the simulation loop built on them.

``Robot.rigid_bodies()`` (rust/src/dynamics.rs) against Pinocchio's ``crba``
and ``nonLinearEffects``; ``DangerFieldController.rollout`` (the closed loop
in rust/src/simulation.rs) against the same loop run with Pinocchio in Python.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import dangerfield as df
from dangerfield import robots, scenarios
from dangerfield.simulation import SimulationDivergedError, simulate

BUILT_IN = ("puma560", "panda", "ur5")


def _pinocchio(model, q, dq):
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
    return M, pin.nonLinearEffects(model, data, q, dq).copy()


def _compare(model, bodies, rng, states=40, scale=3.0):
    """The largest relative differences of M and b + g over random states."""
    worst_m = worst_b = 0.0
    for _ in range(states):
        q = rng.uniform(-scale, scale, model.nq)
        dq = rng.uniform(-scale, scale, model.nv)
        M, b = bodies.mass_and_bias(q, dq)
        M_ref, b_ref = _pinocchio(model, q, dq)
        assert np.array_equal(M, M.T)
        worst_m = max(worst_m, np.abs(M - M_ref).max() / np.abs(M_ref).max())
        worst_b = max(worst_b, np.abs(b - b_ref).max() / np.abs(b_ref).max())
    return worst_m, worst_b


@pytest.mark.parametrize("name", BUILT_IN)
def test_mass_matrix_and_bias_are_pinocchios(name):
    """M (with the Puma 560's armature) and b + g to rounding (measured: at
    most 1.6e-15 relative to the largest entry)."""
    robot = robots.load(name)
    worst = _compare(robot.model, robot.rigid_bodies(), np.random.default_rng(3))
    assert max(worst) < 1e-13, worst


def _branched_model():
    """A tree with revolute and prismatic joints about and along unaligned
    axes, two branches, random inertias and armature. Depth first, as
    Pinocchio's crba needs (each subtree's velocity entries contiguous)."""
    rng = np.random.default_rng(11)
    model = pin.Model()
    joints = [
        (0, pin.JointModelRZ()),
        (1, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, 0.8]))),
        (2, pin.JointModelRevoluteUnaligned(np.array([0.48, 0.6, 0.64]))),
        (3, pin.JointModelPZ()),
        (1, pin.JointModelPX()),  # a second branch off joint 1
        (5, pin.JointModelRY()),
    ]
    for i, (parent, joint) in enumerate(joints):
        j = model.addJoint(parent, joint, pin.SE3.Random(), f"j{i}")
        model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.5, model.nv)
    return model


def test_a_branched_tree_of_revolute_and_prismatic_joints():
    model = _branched_model()
    bodies = robots._rigid_bodies(model)  # (a prismatic joint cannot carry a Robot's chain)
    assert bodies is not None
    worst = _compare(model, bodies, np.random.default_rng(4))
    assert max(worst) < 1e-13, worst


def test_other_joints_have_no_rust_dynamics():
    """A continuous joint (cos, sin): rigid_bodies() is None, simulate falls
    back to Pinocchio, and asking for the Rust loop names the reason."""
    model = pin.Model()
    parent = 0
    for i, joint in enumerate(
        [pin.JointModelRZ(), pin.JointModelRUBY(), pin.JointModelRY(), pin.JointModelRX()]
    ):
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3]))
        parent = model.addJoint(parent, joint, placement, f"j{i}")
        model.addJointFrame(parent)
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    robot = robots.Robot(model, tool_offset=[0.0, 0.0, 0.2])
    assert robot.rigid_bodies() is None
    ctrl = df.DangerFieldController(robot, dt=1e-3)
    with pytest.raises(ValueError, match="revolute and prismatic joints only"):
        ctrl.rollout(pin.neutral(model), np.zeros(model.nv), np.zeros((3, 1, 13)))
    with pytest.raises(ValueError, match="dynamics='rust' needs"):
        simulate("line", robot, duration=0.01, dynamics="rust")
    with pytest.raises(ValueError, match="dynamics must be one of"):
        simulate("line", "panda", duration=0.01, dynamics="ode45")


@pytest.mark.parametrize("robot", ("puma560", "panda"))
@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_the_rust_loop_is_the_pinocchio_loop(robot, scenario):
    """The same 1 s of every run with M and b + g from Rust and from
    Pinocchio: the two differ by rounding, which the switch and the speed
    scaling amplify (measured: q 2.2e-12 rad, q̇ 1e-10 rad/s, the danger
    1e-12 relative) and nothing else."""
    a = simulate(scenario, robot, duration=1.0, dynamics="pinocchio")
    b = simulate(scenario, robot, duration=1.0, dynamics="rust")
    assert a.runs.keys() == b.runs.keys()
    for name in a.runs:
        A, B = a.runs[name], b.runs[name]
        assert A.q.shape == B.q.shape == (1001, A.q.shape[1])
        np.testing.assert_allclose(B.q, A.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(B.dq, A.dq, rtol=0, atol=1e-8)
        np.testing.assert_allclose(B.danger, A.danger, rtol=1e-9, atol=0)
        np.testing.assert_allclose(B.m, A.m, rtol=0, atol=1e-9)
        np.testing.assert_allclose(B.s, A.s, rtol=0, atol=1e-9)
        # The worst point is a maximiser, found to the ascent's tolerance
        # (obstacle.rs, TANGENT_TOL = 1e-9 of the gradient): a rounding-level
        # change of the state can move it by that much (measured 5.7e-9 m),
        # while the danger there, flat at a maximum, moves by far less.
        np.testing.assert_allclose(B.points, A.points, rtol=0, atol=1e-7)
        assert A.summary["m_transitions"] == B.summary["m_transitions"]


def _controller_and_rows(duration=0.3, robot="panda", run="speed_scaling"):
    robot = robots.load(robot)
    p = scenarios.parameters(robot, "crossing")
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    rows = scenarios.obstacle_rows(p["obstacle"], t)
    kw = scenarios.run_controllers("crossing", p)[run]
    trajectory = scenarios.task_trajectory(p["task"])
    make = lambda: df.DangerFieldController(robot, dt=1e-3, trajectory=trajectory, **kw)  # noqa: E731
    return robot, make, rows


def test_a_rollout_in_pieces_is_the_rollout_in_one():
    """The controller's state (clock, filter, speed scale, warm starts)
    carries from one call to the next: pieces give the same bits."""
    robot, make, rows = _controller_and_rows()
    q0, dq0 = robot.q_home, np.zeros(robot.nv)
    whole = make().rollout(q0, dq0, rows)
    ctrl = make()
    parts, q, dq = [], q0, dq0
    for piece in np.array_split(rows, 7):
        part = ctrl.rollout(q, dq, piece)
        parts.append(part)
        q, dq = part.q_next, part.dq_next
    assert whole.stopped is None
    for field in ("q", "dq", "tau", "state", "table"):
        joined = np.concatenate([getattr(p, field) for p in parts])
        assert np.array_equal(joined, getattr(whole, field))
    assert np.array_equal(q, whole.q_next) and np.array_equal(dq, whole.dq_next)
    # the state after a sample is the next sample's
    assert np.array_equal(whole.q[1:], whole.q[:-1] + 1e-3 * whole.dq[1:])


def test_a_rollout_step_is_a_torque_step():
    """Each sample's torque is what torque() returns at the recorded state
    with Pinocchio's M and b + g (to their rounding)."""
    robot, make, rows = _controller_and_rows(0.2)
    roll = make().rollout(robot.q_home, np.zeros(robot.nv), rows)
    ctrl = make()
    for k in range(rows.shape[0]):
        tau = ctrl.torque(roll.q[k], roll.dq[k], df.Obstacles.from_rows(rows[k]))
        np.testing.assert_allclose(tau, roll.tau[k], rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))
        np.testing.assert_allclose(ctrl.last_table, roll.table[k], rtol=1e-9, atol=1e-12)


def test_rollout_stops_where_the_loop_fails():
    """A divergence is reported with its sample (and the samples before kept);
    simulate turns it into SimulationDivergedError with either loop, at the
    same step."""
    steps, messages = {}, {}
    for dynamics in ("rust", "pinocchio"):
        with pytest.raises(SimulationDivergedError, match=r"diverged at step") as info:
            simulate(
                "crossing",
                "puma560",
                duration=1.0,
                params={"kp": 1e9, "kd": 0.0},
                dynamics=dynamics,
            )
        steps[dynamics] = info.value.step
        messages[dynamics] = str(info.value)
    assert steps["rust"] == steps["pinocchio"] > 0
    for message in messages.values():  # Pinocchio's b + g overflows, or the torque
        assert "controller failed" in message and "finite" in message
    robot, make, rows = _controller_and_rows(0.1, "puma560", "baseline")
    ctrl = make()
    ctrl.kp = 1e9
    ctrl.kd = 0.0
    roll = ctrl.rollout(robot.q_home, np.zeros(robot.nv), rows)
    k, finite, message = roll.stopped
    assert 0 < k < rows.shape[0]
    assert (finite and "not finite" in message) or (not finite and message == "")
    assert roll.q.shape == (k, robot.nq) and np.isfinite(roll.q).all()


def test_rollout_bad_input_is_named():
    robot, make, rows = _controller_and_rows(0.01)
    ctrl = make()
    q, dq = robot.q_home, np.zeros(robot.nv)
    with pytest.raises(ValueError, match="q must have shape"):
        ctrl.rollout(q[:3], dq, rows)
    with pytest.raises(ValueError, match="dq"):
        ctrl.rollout(q, np.full(robot.nv, np.nan), rows)
    with pytest.raises(ValueError, match=r"rows must have shape \(K, N, 13\)"):
        ctrl.rollout(q, dq, rows[0])
    bad = rows.copy()
    bad[3, 0, 4] = np.inf
    with pytest.raises(ValueError, match="rows"):
        ctrl.rollout(q, dq, bad)
    with pytest.raises(ValueError, match="one per threshold"):
        df.DangerFieldController(robot, dt=1e-3, thresholds=[1.0, 2.0]).rollout(q, dq, rows)
    with pytest.raises(ValueError, match="control period"):
        df.DangerFieldController(robot).rollout(q, dq, rows)
    empty = ctrl.rollout(q, dq, rows[:0])
    assert empty.q.shape == (0, robot.nq) and empty.stopped is None


def test_runs_on_threads_give_the_same_bits():
    """The runs of a scenario on threads of their own (the default) and one
    after another: every recorded array bit for bit."""
    a = simulate("crossing", "panda", duration=0.5, workers=1)
    b = simulate("crossing", "panda", duration=0.5, workers=3)
    for name in a.runs:
        for field in ("q", "dq", "tau", "m", "s", "points", "danger", "distance"):
            assert np.array_equal(getattr(a.runs[name], field), getattr(b.runs[name], field))
    assert a.summary == b.summary
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        simulate("line", "panda", duration=0.01, workers=0)


def test_a_failing_run_on_a_thread_is_raised_in_run_order():
    """Under a stiff gain without damping the task-only run diverges (the
    danger-controlled ones hold): on threads the same error is raised as one
    after another."""
    kw = dict(duration=1.0, params={"kp": 1e9, "kd": 0.0})
    with pytest.raises(SimulationDivergedError) as serial:
        simulate("crossing", "puma560", workers=1, **kw)
    with pytest.raises(SimulationDivergedError) as threaded:
        simulate("crossing", "puma560", workers=3, **kw)
    assert str(serial.value) == str(threaded.value)
    assert str(serial.value).startswith("baseline: the simulation diverged at step 8")
