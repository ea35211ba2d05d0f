"""Robots at the edges: no joints, one or two joints, a branched tree, continuous
joints. The robot layer works for all of them; the controller, whose task is a
3-D position, says clearly what it needs (at least 3 joints) and works for a
branched or continuous-joint arm."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import robots
from dangerfield.control import DangerFieldController
from dangerfield.obstacles import Obstacles

INERTIAL = (
    '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
    'izz="0.01"/></inertial>'
)


def link(name, collision=""):
    return f'<link name="{name}">{INERTIAL}{collision}</link>'


def joint(name, parent, child, xyz, kind="revolute", axis="0 0 1"):
    limit = '<limit lower="-3" upper="3" effort="100" velocity="5"/>' if kind == "revolute" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def serial(n, kind="revolute", collision=""):
    parts = [link("base", collision)]
    axes = ("0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "0 0 1")
    for i in range(n):
        parts.append(link(f"l{i + 1}", collision))
        parts.append(
            joint(
                f"j{i + 1}",
                "base" if i == 0 else f"l{i}",
                f"l{i + 1}",
                "0 0 0.3" if i else "0 0 0.1",
                kind,
                axes[i % len(axes)],
            )
        )
    parts.append(link("tip"))
    parts.append(joint("fix", f"l{n}" if n else "base", "tip", "0.3 0 0", "fixed"))
    return f'<robot name="arm{n}">' + "".join(parts) + "</robot>"


@pytest.fixture
def write(tmp_path):
    def w(text, name="robot.urdf"):
        p = tmp_path / name
        p.write_text(text)
        return p

    return w


def test_a_robot_without_joints(write):
    zero = write(
        '<robot name="zero"><link name="base"><inertial><mass value="1"/><inertia ixx="0.01" '
        'ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link></robot>'
    )
    robot = robots.load(zero)
    assert (robot.nq, robot.nv, robot.n_segments) == (0, 0, 0)
    q = np.zeros(0)
    assert robot.tool_jacobian(q).shape == (3, 0)
    assert robot.segment_points(q).shape == (1, 3)
    assert robot.closest_point_jacobians(q, [1.0, 0.0, 0.0]).shape == (0, 3, 0)
    with pytest.raises(ValueError, match=r"needs at least 3 joints; robot 'zero' has nv = 0"):
        DangerFieldController(robot)
    # A fixed link with a tool offset is a one-segment robot that cannot move.
    fixed = robots.load(write(serial(0), "fixed.urdf"))
    assert fixed.nv == 0 and fixed.n_segments == 1
    field = fixed.field(np.zeros(0), np.zeros(0), [[0.5, 0.5, 0.0]])
    assert field.shape == (1,) and math.isfinite(field[0])
    assert fixed.closest_point_jacobians(np.zeros(0), [[0.5, 0.5, 0.0]]).shape == (1, 1, 3, 0)


@pytest.mark.parametrize("n", (1, 2))
def test_arms_with_fewer_joints_than_the_task(write, n):
    robot = robots.load(write(serial(n)))
    assert robot.nv == n
    q, dq = np.full(n, 0.3), np.full(n, 0.5)
    J = robot.tool_jacobian(q)
    assert J.shape == (3, n)
    # The Jacobian is the derivative of the tool point.
    h = 1e-7
    for c in range(n):
        e = np.zeros(n)
        e[c] = h
        fd = (robot.tool_point(q + e) - robot.tool_point(q - e)) / (2 * h)
        np.testing.assert_allclose(J[:, c], fd, atol=1e-7)
    pts = np.array([[0.4, 0.3, 0.5], [-0.2, 0.1, 0.3]])
    jac = robot.closest_point_jacobians(q, pts)
    assert jac.shape == (2, robot.n_segments, 3, n)
    assert robot.field(q, dq, pts).shape == (2,)
    assert robot.distances(q, Obstacles.points(pts)).shape == (2, robot.n_segments)
    with pytest.raises(ValueError, match=rf"needs at least 3 joints; robot 'arm{n}' has nv = {n}"):
        DangerFieldController(robot)


def test_a_branched_robot(write):
    # A base with two arms; the tip is on the second, three joints deep.
    parts = [link("base")]
    for side, y in (("a", 0.2), ("b", -0.2)):
        prev = "base"
        for i in range(3):
            name = f"{side}{i}"
            parts.append(link(name))
            parts.append(
                joint(
                    f"j{name}",
                    prev,
                    name,
                    f"0 {y if i == 0 else 0} 0.3",
                    "revolute",
                    ("0 0 1", "0 1 0", "0 1 0")[i],
                )
            )
            prev = name
    parts.append(link("tip"))
    parts.append(joint("fix", "b2", "tip", "0.25 0 0", "fixed"))
    robot = robots.load(write('<robot name="tree">' + "".join(parts) + "</robot>"), tip_frame="tip")
    assert robot.nv == 6
    # The chain runs along the tip's branch only; the other arm moves no segment.
    joints = [robot.model.names[int(j)] for j in robot.segment_joints]
    assert all(not name.startswith("ja") for name in joints)
    assert np.all(robot.segment_support[:, :3] == 0.0)
    q = np.array([0.3, -0.4, 0.5, 0.2, 0.6, -0.3])
    dq = np.array([5.0, 5.0, 5.0, 0.0, 0.0, 0.0])  # only the other arm moves
    r_a, v_a, r_b, v_b = robot.segments(q, dq)
    assert np.all(v_a == 0) and np.all(v_b == 0)
    ctrl = DangerFieldController(robot, thresholds=math.inf)
    tau = ctrl.torque(q, np.zeros(6), Obstacles.spheres([0.4, -0.4, 0.6], 0.05))
    assert tau.shape == (6,) and np.all(np.isfinite(tau))
    # At rest on target: gravity compensation and the subtask in the null space.
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    N = ctrl.task_model(q, np.zeros(6)).N
    np.testing.assert_allclose(tau, g + N.T @ ctrl.last_tau_subtask, atol=1e-9)


def test_continuous_joints(write):
    robot = robots.load(write(serial(4, kind="continuous")))
    assert robot.nq == 8 and robot.nv == 4  # (cos, sin) per joint
    q = pin.neutral(robot.model)
    dq = np.array([0.3, -0.2, 0.4, 0.1])
    J = robot.tool_jacobian(q)
    qn = pin.integrate(robot.model, q, 1e-7 * dq)
    fd = (robot.tool_point(qn) - robot.tool_point(q)) / 1e-7
    np.testing.assert_allclose(J @ dq, fd, atol=1e-6)
    ctrl = DangerFieldController(robot, dt=1e-3)
    data = robot.model.createData()
    obs = Obstacles.spheres([0.6, 0.3, 0.5], 0.05)
    x0 = robot.tool_point(q)
    for _ in range(300):
        tau = ctrl.torque(q, dq, obs)
        dq = dq + 1e-3 * pin.aba(robot.model, data, q, dq, tau)
        q = pin.integrate(robot.model, q, 1e-3 * dq)
    assert np.linalg.norm(robot.tool_point(q) - x0) < 5e-3  # the task holds


def test_collision_geometry_gives_link_radii(write):
    def cyl(r, xyz, rpy="0 0 0", length=0.3):
        return (
            f'<collision><origin xyz="{xyz}" rpy="{rpy}"/><geometry><cylinder radius="{r}" '
            f'length="{length}"/></geometry></collision>'
        )

    text = (
        '<robot name="cyl">'
        + link("base")
        + link("l1", cyl(0.05, "0 0 0.15"))
        + joint("j1", "base", "l1", "0 0 0", "revolute", "0 0 1")
        + link("l2", cyl(0.04, "0 0 0.15"))
        + joint("j2", "l1", "l2", "0 0 0.3", "revolute", "0 1 0")
        + link("l3", cyl(0.03, "0.15 0 0", "0 1.5707963267948966 0"))
        + joint("j3", "l2", "l3", "0 0 0.3", "revolute", "0 1 0")
        + link("tip")
        + joint("fix", "l3", "tip", "0.3 0 0", "fixed")
        + "</robot>"
    )
    robot = robots.load(write(text))
    assert robot.n_segments == 3
    # Each segment's capsule just contains its body's cylinder (its rim at the ends).
    np.testing.assert_allclose(robot.link_radii, [0.05, 0.04, 0.03], rtol=1e-9)
    bare = robots.load(write(serial(3), "bare.urdf"))
    assert np.all(bare.link_radii == 0.0)
    with pytest.raises(ValueError, match=r"link_radii must be a scalar or have shape \(4,\)"):
        robots.Robot(bare.model, link_radii=[0.1, 0.2])
    with pytest.raises(ValueError, match="link_radii must be >= 0"):
        robots.Robot(bare.model, link_radii=-0.1)
    with pytest.raises(ValueError, match="link_radii names unknown joints"):
        robots.Robot(bare.model, link_radii={"elbow": 0.1})
    r = robots.Robot(bare.model, link_radii={"j2": 0.07})
    assert sorted(set(r.link_radii.tolist())) == [0.0, 0.07]


def test_a_task_the_arm_cannot_move_in_raises_instead_of_nan(write):
    """A planar arm (every joint about z) cannot move its tool point along z:
    J M⁻¹ Jᵀ is singular, and torque() raises rather than return NaN."""
    parts = [link("base")]
    for i in range(3):
        parts.append(link(f"l{i + 1}"))
        parts.append(
            joint(
                f"j{i + 1}",
                "base" if i == 0 else f"l{i}",
                f"l{i + 1}",
                "0.3 0 0" if i else "0 0 0.1",
                "revolute",
                "0 0 1",
            )
        )
    parts.append(link("tip"))
    parts.append(joint("fix", "l3", "tip", "0.3 0 0", "fixed"))
    robot = robots.load(write('<robot name="planar">' + "".join(parts) + "</robot>"))
    ctrl = DangerFieldController(robot)
    with pytest.raises(ValueError, match="task-space inertia is singular"):
        ctrl.torque(np.array([0.3, 0.5, -0.4]), np.zeros(3))
