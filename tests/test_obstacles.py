"""Obstacles (points, spheres, capsules, each moving), human arms, and the danger
at an obstacle: the largest field over its surface, for the robot's motion
relative to the obstacle."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dangerfield as df
from dangerfield import human, robots
from dangerfield.control import DangerFieldController
from dangerfield.obstacles import Obstacles, as_obstacles


@pytest.fixture(scope="module")
def panda():
    return robots.load("panda")


def capsule_surface(a, b, r, n_ring=100, n_along=60, n_cap=2000):
    """≥ 10⁴ points spread over a capsule's surface (cylinder and both caps)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    e = b - a
    w = e / np.linalg.norm(e)
    u = np.cross(w, [1.0, 0.0, 0.0])
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(w, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    phi = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    t = np.linspace(0, 1, n_along)
    cyl = (a + t[:, None, None] * e) + r * ring[None]
    sph = fibonacci(2 * n_cap)
    cap_a = a + r * sph[sph @ w <= 0]
    cap_b = b + r * sph[sph @ w >= 0]
    return np.vstack([cyl.reshape(-1, 3), cap_a, cap_b])


def fibonacci(n):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    phi = np.pi * (3 - np.sqrt(5)) * i
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


# --------------------------------------------------------------------------
# the type


def test_shapes_follow_from_the_numbers():
    o = Obstacles(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
        [[0, 0, 0], [1, 0, 0], [0, 1.5, 0], [0, 0, 1.2]],
        [0.0, 0.2, 0.0, 0.1],
    )
    assert o.shapes == ("point", "sphere", "segment", "capsule")
    assert len(o) == 4 and o.rows.shape == (4, 13)
    assert np.array_equal(o.rows[:, 12], [0.0, 0.2, 0.0, 0.1])
    with pytest.raises(AttributeError, match="immutable"):
        o.radius = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        o.a[0, 0] = 1.0
    assert (o + Obstacles.points([5.0, 5.0, 5.0])).shapes[-1] == "point"
    assert o[1:3].shapes == ("sphere", "segment")
    moved = Obstacles.spheres([0.0, 0.0, 0.0], 0.1, v=[1.0, 2.0, 3.0]).moved(0.5)
    assert np.array_equal(moved.a, [[0.5, 1.0, 1.5]])
    assert np.array_equal(Obstacles.from_rows(o.rows).rows, o.rows)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        (([0.0, 0.0, math.nan],), {}, r"a must be finite, got nan at index \(2,\)"),
        (([[0.0, 0.0]],), {}, r"a must have shape \(N, 3\) or \(3,\), got \(1, 2\)"),
        (([0.0, 0.0, 0.0], [1.0, 0.0, math.inf]), {}, "b must be finite"),
        (([0.0, 0.0, 0.0], [[1.0, 0, 0], [2.0, 0, 0]]), {}, r"b must have shape \(1, 3\)"),
        (([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], -0.1), {}, r"radius must be >= 0, got -0.1"),
        (([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.1, 0.2]), {}, r"radius must be a scalar or"),
        (([0.0, 0.0, 0.0],), dict(va=[0.0, math.nan, 0.0]), "va must be finite"),
        (([0.0, 0.0, 0.0],), dict(va=[1.0, 0, 0], vb=[2.0, 0, 0]), "has one velocity"),
        (("abc",), {}, "a must be an array of real numbers"),
    ],
)
def test_bad_obstacles_are_value_errors_naming_the_argument(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        Obstacles(*args, **kwargs)


def test_series_checks_every_step_at_once():
    rows = np.zeros((5, 2, 13))
    rows[:, 1, 6] = 1.0
    steps = Obstacles.series(rows)
    assert len(steps) == 5 and steps[0].shapes == ("point", "segment")
    bad = rows.copy()
    bad[3, 1, 12] = -1.0
    with pytest.raises(ValueError, match="radius"):
        Obstacles.series(bad)
    bad = rows.copy()
    bad[2, 0, 4] = 1.0  # a point with va != vb
    with pytest.raises(ValueError, match="va == vb"):
        Obstacles.series(bad)
    with pytest.raises(ValueError, match=r"rows must have shape \(K, N, 13\)"):
        Obstacles.series(np.zeros((2, 13)))


def test_as_obstacles_takes_points_and_spheres():
    assert len(as_obstacles(None)) == 0
    p = as_obstacles([0.1, 0.2, 0.3])
    assert p.shapes == ("point",)
    s = as_obstacles([[0.1, 0.2, 0.3], [1, 1, 1]], radii=0.2)
    assert s.shapes == ("sphere", "sphere")
    with pytest.raises(ValueError, match="radii must be >= 0"):
        as_obstacles([[0.1, 0.2, 0.3]], radii=-1.0)
    with pytest.raises(ValueError, match="radii= is only for"):
        as_obstacles(s, radii=0.1)


# --------------------------------------------------------------------------
# human arms


def test_an_arm_is_three_capsules_with_documented_radii():
    pts = np.array([[0.0, 0, 1.4], [0.0, 0, 1.12], [0.0, 0, 0.87], [0.0, 0, 0.78]])
    vel = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.4, 0, 0]])
    arm = human.arm(*pts, velocities=vel)
    assert arm.shapes == ("capsule",) * 3
    assert np.array_equal(arm.a, pts[:3]) and np.array_equal(arm.b, pts[1:])
    assert np.array_equal(arm.va, vel[:3]) and np.array_equal(arm.vb, vel[1:])
    r = human.ARM_RADII
    assert arm.radius.tolist() == [r["upper_arm"], r["forearm"], r["hand"]]
    thin = human.arm(*pts, radii={"hand": 0.03})
    assert thin.radius[2] == 0.03 and np.all(thin.va == 0)
    with pytest.raises(ValueError, match="unknown key 'finger'"):
        human.arm(*pts, radii={"finger": 0.01})
    with pytest.raises(ValueError, match=r"radii\['hand'\] must be a finite number >= 0"):
        human.arm(*pts, radii={"hand": -0.01})
    with pytest.raises(ValueError, match=r"velocities must have shape \(4, 3\)"):
        human.arm(*pts, velocities=vel[:3])
    with pytest.raises(ValueError, match="elbow must be finite"):
        human.arm(pts[0], [0.0, math.nan, 1.0], pts[2], pts[3])


def test_an_upper_body():
    pts = {
        "pelvis": [0.0, 0, 0.9],
        "neck": [0.0, 0, 1.45],
        "head": [0.0, 0, 1.62],
        "left_shoulder": [0.0, 0.2, 1.4],
        "left_elbow": [0.0, 0.25, 1.12],
        "left_wrist": [0.0, 0.27, 0.87],
        "left_hand": [0.0, 0.27, 0.78],
        "right_shoulder": [0.0, -0.2, 1.4],
        "right_elbow": [0.3, -0.2, 1.4],
        "right_wrist": [0.55, -0.2, 1.4],
        "right_hand": [0.64, -0.2, 1.4],
    }
    body = human.upper_body(pts, {"right_hand": [0.5, 0.0, 0.0]})
    assert body.shapes == ("capsule", "sphere") + ("capsule",) * 6
    assert body.radius[0] == human.BODY_RADII["torso"]
    assert np.array_equal(body.vb[-1], [0.5, 0.0, 0.0])
    assert len(human.upper_body(pts, arms=("right",))) == 5
    with pytest.raises(ValueError, match="points must have a 'neck' entry"):
        human.upper_body({k: v for k, v in pts.items() if k != "neck"})
    with pytest.raises(ValueError, match="velocities has keys without a point"):
        human.upper_body(pts, {"tail": [0, 0, 0]})


# --------------------------------------------------------------------------
# the danger at an obstacle


@pytest.mark.parametrize("seed", range(4))
def test_worst_point_of_a_capsule_beats_a_dense_sampling(panda, seed):
    """The value is at least the maximum over ≥ 10⁴ surface points (relative 1e-12),
    the point lies on the surface and the gradient is normal to it there."""
    rng = np.random.default_rng(seed)
    while True:  # a random state and a capsule clear of the robot
        q = panda.q_home + 0.3 * rng.normal(size=panda.nv)
        dq = rng.normal(size=panda.nv)
        pts = panda.segment_points(q)
        k = int(rng.integers(1, len(pts) - 1))
        mid = 0.5 * (pts[k] + pts[k + 1])
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        a = mid + (0.25 + panda.link_radii.max()) * d
        side = np.cross(d, rng.normal(size=3))
        b = a + 0.2 * side / np.linalg.norm(side) + 0.1 * d
        v_a, v_b = 0.5 * rng.normal(size=3), 0.5 * rng.normal(size=3)
        r = 0.05
        obs = Obstacles.capsules(a, b, r, v_a, v_b)
        if panda.distances(q, obs).min() > 0.02:
            break
    ctrl = DangerFieldController(panda, thresholds=math.inf, k1=1.0, k2=0.5, gamma=1.5)
    ctrl.torque(q, dq, obs)
    w, v_o = ctrl.last_points[0], ctrl.last_obstacle_velocity[0]
    # v_o is the velocity of the axis point nearest the robot.
    r_a, v_ra, r_b, v_rb = panda.segments(q, dq)
    surf = capsule_surface(a, b, r)
    assert len(surf) >= 10_000
    field = df.cumulative_field(surf, r_a, v_ra - v_o, r_b, v_rb - v_o, k1=1.0, k2=0.5, gamma=1.5)
    assert ctrl.last_danger[0] >= field.max() * (1 - 1e-12)
    # On the surface ...
    t = np.clip((w - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    assert abs(np.linalg.norm(w - (a + t * (b - a))) - r) < 1e-12
    # ... where the field's gradient is normal to it.
    _, g = df.cumulative_field_gradient(
        w, r_a, v_ra - v_o, r_b, v_rb - v_o, k1=1.0, k2=0.5, gamma=1.5
    )
    n = w - (a + t * (b - a))
    n /= np.linalg.norm(n)
    tangential = g - (g @ n) * n
    assert np.linalg.norm(tangential) <= 1e-7 * np.linalg.norm(g)
    assert g @ n > 0  # the field rises outwards, towards the robot outside
    # The velocity subtracted is the obstacle's at its axis point nearest the robot.
    gaps = []
    for s in np.linspace(0, 1, 2001):
        gaps.append(panda.distances(q, Obstacles.points(a + s * (b - a))).min())
    s_near = np.linspace(0, 1, 2001)[int(np.argmin(gaps))]
    assert np.allclose(v_o, v_a + s_near * (v_b - v_a), atol=2e-3 * np.abs(v_b - v_a).max())


def test_an_obstacle_moving_with_the_robot_sees_only_the_static_part():
    """A chain translating at v with the obstacle at v: no relative motion, so no
    kinetic part (the Rust core, on a chain of three prismatic dofs)."""
    chain = np.array([[0.0, 0, 0], [0.0, 0, 0.3], [0.2, 0, 0.5]])
    v = np.array([0.3, -0.2, 0.1])
    jac = np.zeros((6, 3))
    jac[0:3, 0:3] = np.eye(3)  # three prismatic dofs moving the whole chain
    support = np.ones((3, 3))
    from dangerfield import _core

    moving = Obstacles.spheres([0.3, 0.2, 0.3], 0.05, v=v)
    still = Obstacles.spheres([0.3, 0.2, 0.3], 0.05)
    outs = [
        _core.chain_subtask(
            o.rows,
            None,
            chain,
            np.zeros(2),
            jac,
            v,
            None,
            support,
            np.ones((2, 3)),
            1.0,
            1.0,
            1.0,
            1.0,
            0,
        )
        for o in (moving, still)
    ]
    static, kinetic = outs[0][2], outs[0][3]
    assert kinetic[0] == 0.0 and static[0] > 0
    assert outs[1][3][0] > 0.0  # standing still, it sees the robot's motion
    np.testing.assert_array_equal(outs[0][1], [v])  # the velocity subtracted


def test_a_person_approaching_is_more_dangerous_than_one_retreating(panda):
    q, dq = panda.q_home, np.zeros(panda.nv)
    x = panda.tool_point(q)
    c = x + [0.45, 0.0, 0.0]
    ctrl = DangerFieldController(panda, thresholds=math.inf)
    for speed in (0.2, 1.0):
        towards = Obstacles.spheres(c, 0.05, v=[-speed, 0.0, 0.0])
        away = Obstacles.spheres(c, 0.05, v=[speed, 0.0, 0.0])
        ctrl.torque(q, dq, towards)
        d_in, s_in = ctrl.last_danger[0], ctrl.last_static[0]
        ctrl.torque(q, dq, away)
        d_out, s_out = ctrl.last_danger[0], ctrl.last_static[0]
        # (each at its own worst point: the static parts differ a little)
        assert d_in > d_out and s_in == pytest.approx(s_out, rel=0.05)
    # A human arm reaching in: its kinetic part is positive.
    arm = human.arm(
        x + [0.6, 0, 0.3],
        x + [0.5, 0, 0.15],
        x + [0.35, 0, 0.05],
        x + [0.3, 0, 0.03],
        velocities=[[0, 0, 0], [-0.3, 0, 0], [-0.6, 0, 0], [-0.7, 0, 0]],
    )
    ctrl.torque(q, dq, arm)
    assert np.all(ctrl.last_kinetic > 0) and ctrl.last_danger.shape == (3,)


def test_robot_distances_are_capsule_distances(panda):
    q = panda.q_home
    pts = panda.segment_points(q)
    mid = 0.5 * (pts[2] + pts[3])
    e = pts[3] - pts[2]
    n = np.cross(e, [0.0, 1.0, 0.0])
    n /= np.linalg.norm(n)
    for gap in (0.3, 0.05, 0.0, -0.02):
        c = mid + (panda.link_radii[2] + 0.1 + gap) * n
        d = panda.distances(q, Obstacles.spheres(c, 0.1))
        assert d.shape == (1, panda.n_segments)
        assert d[0, 2] == pytest.approx(gap, abs=1e-12)
    with pytest.raises(ValueError, match="obstacles must have shape"):
        panda.distances(q, np.zeros((2, 2)))
