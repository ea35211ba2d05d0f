"""The danger field controller (Section V, eqs. 14–19).

The fast path of ``DangerFieldController.torque`` is checked against the plain
formulas (``task_model`` and the robot layer's closest-point Jacobians and
danger vectors), the task-space identities, and the closed-loop behaviours the
paper relies on: the task holds, the subtask acts in the null space only, the
switch of eq. (17), its filter, and the sign of the virtual force.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import robots
from dangerfield.control import DangerFieldController
from dangerfield.obstacles import Obstacles

NAMES = ("puma560", "panda", "ur5")


@pytest.fixture(scope="module")
def loaded():
    return {name: robots.load(name) for name in NAMES}


def states(robot, n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield robot.q_home + 0.3 * rng.normal(size=robot.nq), rng.normal(size=robot.nv)


def robot_parts(robot, q, dq, points, **kw):
    import dangerfield as df

    return df.field_parts(points, *robot.segments(q, dq), **kw)


def obstacles_near(robot, q, n, seed, offset=0.15):
    """n points at ``offset`` m from random points of the chain's link capsules, sideways."""
    rng = np.random.default_rng(seed)
    pts = robot.segment_points(q)
    out = []
    while len(out) < n:
        k = int(rng.integers(1, len(pts) - 1))
        p = pts[k] + rng.uniform(0.2, 0.8) * (pts[k + 1] - pts[k])
        d = rng.normal(size=3)
        d -= d @ (pts[k + 1] - pts[k]) / np.sum((pts[k + 1] - pts[k]) ** 2) * (pts[k + 1] - pts[k])
        r = p + (offset + robot.link_radii[k]) * d / np.linalg.norm(d)
        if robot.distances(q, r[None]).min() > 0.5 * offset:  # clear of every link's capsule
            out.append(r)
    return np.array(out)


# --------------------------------------------------------------------------
# the task-space model


@pytest.mark.parametrize("name", NAMES)
def test_task_space_identities_1e_10(loaded, name):
    robot = loaded[name]
    ctrl = DangerFieldController(robot)
    for q, dq in states(robot, 5, seed=1):
        tm = ctrl.task_model(q, dq)
        n = robot.nv
        assert np.allclose(tm.A, np.linalg.inv(tm.J @ np.linalg.solve(tm.M, tm.J.T)), rtol=1e-10)
        assert np.allclose(tm.A, tm.A.T, atol=1e-10 * np.abs(tm.A).max())
        assert np.abs(tm.N @ tm.Jbar).max() < 1e-10
        assert np.abs(tm.J @ tm.N).max() < 1e-10
        assert np.abs(tm.N @ tm.N - tm.N).max() < 1e-10
        assert np.abs(tm.J @ tm.Jbar - np.eye(3)).max() < 1e-10
        # N is M-orthogonal: M N is symmetric (Nᵀ M = M N), so Nᵀ D q̇ damps N q̇ only.
        MN = tm.M @ tm.N
        assert np.abs(MN - MN.T).max() < 1e-10 * np.abs(tm.M).max()
        # eq. (14)–(16): A ẍ + h + p = J̄ᵀ T for the joint dynamics (13).
        T = np.random.default_rng(0).normal(size=n)
        ddq = np.linalg.solve(tm.M, T - tm.b - tm.g)
        ddx = tm.J @ ddq + tm.dJdq
        assert np.allclose(tm.A @ ddx + tm.h + tm.p, tm.Jbar.T @ T, rtol=1e-9, atol=1e-9)
        # The pieces agree with the robot layer and with ABA.
        assert np.allclose(tm.J, robot.tool_jacobian(q), atol=1e-12)
        assert np.allclose(tm.x, robot.tool_point(q), atol=1e-12)
        data = robot.model.createData()
        assert np.allclose(ddq, pin.aba(robot.model, data, q, dq, T), rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_last_acceleration_is_abas_to_rounding(loaded, name):
    """q̈ = M⁻¹(T − b − g) from the step's Cholesky factor of M: Pinocchio's ABA
    at (q, q̇, T) within the forward error of a backward-stable solve,
    nv·cond(M)·eps relative (measured: at most 0.1 cond(M)·eps)."""
    robot = loaded[name]
    ctrl = DangerFieldController(robot, k_F=1.0)
    data = robot.model.createData()
    eps = np.finfo(float).eps
    for i, (q, dq) in enumerate(states(robot, 20, seed=3)):
        obstacles = obstacles_near(robot, q, 2, seed=i)
        tau = ctrl.torque(q, dq, obstacles)
        assert np.any(ctrl.last_tau_subtask != 0.0)  # the danger subtask acts
        want = pin.aba(robot.model, data, q, dq, tau)
        M = pin.crba(robot.model, data, q)
        bound = robot.nv * np.linalg.cond(M) * eps * np.abs(want).max()
        assert np.abs(ctrl.last_acceleration - want).max() <= bound


@pytest.mark.parametrize("name", NAMES)
def test_dJdq_matches_finite_differences(loaded, name):
    robot = loaded[name]
    ctrl = DangerFieldController(robot)
    h = 1e-6
    for q, dq in states(robot, 3, seed=2):
        tm = ctrl.task_model(q, dq)
        fd = (robot.tool_jacobian(q + h * dq) - robot.tool_jacobian(q - h * dq)) / (2 * h) @ dq
        assert np.allclose(tm.dJdq, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


# --------------------------------------------------------------------------
# the control law, against the plain formulas


@pytest.mark.parametrize("name", NAMES)
def test_torque_is_eq_18(loaded, name):
    robot = loaded[name]
    kw = dict(k_F=1.5, k1=1.2, k2=0.7, gamma=1.3, kp=250.0, kd=30.0, damping=4.0)
    for i, (q, dq) in enumerate(states(robot, 3, seed=3)):
        obs = obstacles_near(robot, q, 3, seed=i)
        target = robot.tool_point(q) + [0.01, -0.02, 0.005]
        ctrl = DangerFieldController(robot, x_desired=target, switch="step", **kw)
        danger = robot.field(q, dq, obs, k1=1.2, k2=0.7, gamma=1.3)
        dvec = robot.danger_vector(q, dq, obs, k1=1.2, k2=0.7, gamma=1.3)
        Jc = robot.closest_point_jacobians(q, obs)  # (N, L, 3, n)
        t_sub = np.einsum("nlkc,nk->c", Jc, 1.5 * dvec)  # eq. (19)
        tm = ctrl.task_model(q, dq)
        D = 4.0 * tm.M
        xdd = 250.0 * (ctrl.x_desired - tm.x) - 30.0 * tm.dx
        t_task = tm.J.T @ (tm.A @ xdd + tm.h + tm.p) + tm.N.T @ (tm.b + tm.g - D @ dq)
        for th, m in ((danger.max() * 1.01, 1.0), (danger.max() * 0.99, 0.0)):
            ctrl.thresholds = th
            tau = ctrl.torque(q, dq, obs)
            I = np.eye(robot.nv)
            expected = (
                m * t_task + ((1 - m) * I + m * tm.N.T) @ t_sub + (1 - m) * (tm.b + tm.g - D @ dq)
            )
            scale = np.abs(expected).max()
            assert ctrl.last_m == m
            assert np.abs(tau - expected).max() < 1e-10 * scale
            assert np.allclose(ctrl.last_tau_subtask, t_sub, rtol=1e-11, atol=1e-11 * scale)
            assert np.allclose(ctrl.last_tau_task, t_task, rtol=1e-10, atol=1e-10 * scale)
            assert np.allclose(ctrl.last_danger, danger, rtol=1e-13)
            assert np.allclose(ctrl.last_danger_vector, dvec, rtol=1e-12, atol=1e-12)
            closest, _, dist = robot.closest_points(q, obs)
            assert np.allclose(ctrl.last_closest, closest, atol=1e-14)
            gaps = (dist - robot.link_radii[None, :]).min(axis=1)
            assert np.allclose(ctrl.last_distance, gaps, atol=1e-14)
            assert np.allclose(robot.distances(q, obs).min(axis=1), gaps, atol=1e-14)
            # Points at rest: the worst point is the point, the kinetic part the link motion's.
            assert np.array_equal(ctrl.last_points, obs)
            assert np.all(ctrl.last_obstacle_velocity == 0.0)
            S, K = robot_parts(robot, q, dq, obs, k1=1.2, k2=0.7, gamma=1.3)
            assert np.allclose(ctrl.last_static, S, rtol=1e-13)
            assert np.allclose(ctrl.last_kinetic, K, rtol=1e-12, atol=1e-13 * np.abs(S).max())


def test_spheres_take_the_danger_at_their_worst_point(loaded):
    """The danger at a sphere is the field's maximum over its surface (see test_obstacles)."""
    robot = loaded["panda"]
    q, dq = robot.q_home, np.full(robot.nv, 0.2)
    centres = obstacles_near(robot, q, 2, seed=5, offset=0.35)
    radii = np.array([0.05, 0.1])
    ctrl = DangerFieldController(robot)
    ctrl.torque(q, dq, centres, radii=radii)
    # On the surface, at least the field anywhere on a dense sampling of it.
    assert np.allclose(np.linalg.norm(ctrl.last_points - centres, axis=1), radii, rtol=1e-14)
    for j in range(2):
        u = fibonacci_sphere(10_000)
        sampled = robot.field(q, dq, centres[j] + radii[j] * u)
        assert ctrl.last_danger[j] >= sampled.max() * (1 - 1e-12)
    np.testing.assert_allclose(ctrl.last_danger, robot.field(q, dq, ctrl.last_points), rtol=1e-13)
    gaps = robot.distances(q, Obstacles.spheres(centres, radii)).min(axis=1)
    np.testing.assert_allclose(ctrl.last_distance, gaps, rtol=1e-13)
    # A scalar radius is broadcast; the same obstacles as Obstacles give the same torque.
    tau_a = ctrl.torque(q, dq, centres, radii=0.05)
    tau_b = ctrl.torque(q, dq, Obstacles.spheres(centres, 0.05))
    np.testing.assert_allclose(tau_a, tau_b, rtol=1e-12)
    # A sphere reaching into a link's capsule: +inf, the task suspended, the
    # torque finite, and the status says which obstacle touches which link.
    tau = ctrl.torque(q, dq, centres, radii=[1.0, 0.05])
    assert np.all(np.isfinite(tau))
    assert ctrl.last_danger[0] == math.inf and ctrl.last_m == 0.0
    assert ctrl.last_distance[0] <= 0.0
    assert np.all(ctrl.last_danger_vector[0] == 0.0)
    assert ctrl.last_status.startswith("contact: obstacle 0 touches link ")


def fibonacci_sphere(n):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (3 - np.sqrt(5)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def test_no_obstacles_and_default_target(loaded):
    robot = loaded["puma560"]
    ctrl = DangerFieldController(robot)
    q = robot.q_home + 0.1
    tau_none = ctrl.torque(q, np.zeros(6))
    assert np.allclose(ctrl.x_desired, robot.tool_point(q), atol=1e-15)
    assert ctrl.last_m == 1.0 and ctrl.last_danger.shape == (0,)
    assert ctrl.last_closest.shape == (0, robot.n_segments, 3)
    assert np.array_equal(ctrl.torque(q, np.zeros(6), np.zeros((0, 3))), tau_none)
    # At rest on target: the torque is gravity compensation.
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    assert np.allclose(tau_none, g, atol=1e-10)
    # The target stays where the first call was, until reset().
    ctrl.torque(robot.q_home, np.zeros(6))
    assert np.allclose(ctrl.x_desired, robot.tool_point(q), atol=1e-15)
    ctrl.reset()
    ctrl.torque(robot.q_home, np.zeros(6))
    assert np.allclose(ctrl.x_desired, robot.tool_point(robot.q_home), atol=1e-15)
    # A per-call target does not replace the stored one.
    ctrl.torque(robot.q_home, np.zeros(6), x_desired=[0.5, 0.0, 0.5])
    assert np.allclose(ctrl.x_desired, robot.tool_point(robot.q_home), atol=1e-15)
    assert np.allclose(ctrl.last_x_error, np.array([0.5, 0.0, 0.5]) - ctrl.last_x)


# --------------------------------------------------------------------------
# closed-loop behaviour


def _simulate(robot, ctrl, q, dq, seconds, obstacles=None, dt=1e-3, model=None):
    model = robot.model if model is None else model
    data = model.createData()
    errors = []
    for _ in range(int(round(seconds / dt))):
        tau = ctrl.torque(q, dq, obstacles)
        errors.append(np.linalg.norm(ctrl.last_x_error))
        dq = dq + dt * pin.aba(model, data, q, dq, tau)
        q = pin.integrate(model, q, dq * dt)
    return q, dq, np.array(errors)


@pytest.mark.parametrize("name", ("puma560", "panda"))
def test_tool_point_holds_under_aba_1e_4(loaded, name):
    """m = 1, no obstacle, a null-space initial velocity: the tool point stays within 0.1 mm."""
    robot = loaded[name]
    ctrl = DangerFieldController(robot)
    q = robot.q_home.copy()
    tm = ctrl.task_model(q, np.zeros(robot.nv))
    dq = tm.N @ np.random.default_rng(7).normal(size=robot.nv)  # J dq = 0
    assert np.abs(tm.J @ dq).max() < 1e-12 and np.linalg.norm(dq) > 0.3
    q_end, dq_end, errors = _simulate(robot, ctrl, q, dq, 0.5)
    assert errors.max() < 1e-4
    assert np.linalg.norm(robot.tool_point(q_end) - ctrl.x_desired) < 1e-4
    # The null-space damping has slowed the posture motion down.
    assert np.linalg.norm(dq_end) < 0.1 * np.linalg.norm(dq)


@pytest.mark.parametrize("name", NAMES)
def test_projected_subtask_does_not_accelerate_tool_point_1e_10(loaded, name):
    robot = loaded[name]
    ctrl = DangerFieldController(robot, k_F=2.0)
    for i, (q, dq) in enumerate(states(robot, 3, seed=11)):
        obs = obstacles_near(robot, q, 3, seed=20 + i)
        ctrl.torque(q, dq, obs)
        t_sub = ctrl.last_tau_subtask
        tm = ctrl.task_model(q, dq)
        assert np.linalg.norm(t_sub) > 1.0
        # J M⁻¹ Nᵀ T = 0: the projected subtask adds no tool point acceleration.
        acc = tm.J @ np.linalg.solve(tm.M, tm.N.T @ t_sub)
        free = tm.J @ np.linalg.solve(tm.M, t_sub)
        assert np.abs(acc).max() < 1e-10 * np.abs(free).max()


@pytest.mark.parametrize("name", NAMES)
def test_subtask_pushes_robot_away(loaded, name):
    """F = +k_F CDF⃗(r_j) at the closest points: the closest point moves away from r_j."""
    robot = loaded[name]
    model = pin.Model(robot.model)
    model.gravity.linear[:] = 0.0
    checked = 0
    for i, (q, _) in enumerate(states(robot, 8, seed=13)):
        dq = np.zeros(robot.nv)
        obs = obstacles_near(robot, q, 1, seed=40 + i, offset=0.12)
        closest, _, dist = robot.closest_points(q, obs[0])
        k = int(dist.argmin())
        if robot.segment_joints[k] == 0:
            continue  # nearest to a link fixed to the base: nothing can move it
        checked += 1
        # a tiny threshold: m = 0, the subtask acts alone
        ctrl = DangerFieldController(robot, k_F=1.0, thresholds=1e-9)
        ctrl.torque(q, dq, obs)
        t_sub = ctrl.last_tau_subtask
        c, r = closest[k], obs[0]
        away = (c - r) / np.linalg.norm(c - r)
        # The danger vector at the obstacle points at the robot ...
        assert ctrl.last_danger_vector[0] @ away > 0.5 * ctrl.last_danger[0]
        # ... and the pure subtask torque accelerates the closest point away.
        Jc = robot.closest_point_jacobians(q, obs[0])[k]
        tm = ctrl.task_model(q, dq)
        acc = Jc @ np.linalg.solve(tm.M, t_sub)
        assert acc @ away > 0
        # Integrated without gravity, the robot's distance to the obstacle grows.
        d0 = dist.min()
        data = model.createData()
        qq, vv = q.copy(), dq.copy()
        for _ in range(50):
            vv = vv + 1e-3 * pin.aba(model, data, qq, vv, t_sub)
            qq = pin.integrate(model, qq, vv * 1e-3)
        assert robot.closest_points(qq, obs[0])[2].min() > d0
    assert checked >= 4


# --------------------------------------------------------------------------
# the switch and its filter


def test_m_switches_at_the_threshold(loaded):
    robot = loaded["panda"]
    q, dq = robot.q_home, np.full(robot.nv, 0.1)
    obs = obstacles_near(robot, q, 3, seed=8)
    # The danger the controller computes (in one Rust call over its own chain)
    # is the field of the robot's segments, up to rounding ...
    probe = DangerFieldController(robot, thresholds=math.inf)
    probe.torque(q, dq, obs)
    danger = probe.last_danger.copy()
    np.testing.assert_allclose(danger, robot.field(q, dq, obs), rtol=1e-13)
    # ... and eq. (17) as printed compares exactly that value with the threshold.
    ctrl = DangerFieldController(robot, thresholds=danger.max(), switch="step")  # CDF <= Δ: m = 1
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 1.0 and ctrl.last_m_raw == 1.0
    ctrl.thresholds = np.nextafter(danger.max(), 0.0)
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 0.0
    # Per obstacle: every one of them must be at or below its own threshold.
    j = int(danger.argmin())
    th = np.full(3, 1e9)
    th[j] = danger[j]
    ctrl = DangerFieldController(robot, thresholds=th, switch="step")
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 1.0
    th[j] = np.nextafter(danger[j], 0.0)
    ctrl = DangerFieldController(robot, thresholds=th, switch="step")
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 0.0
    # inf never suspends.
    ctrl = DangerFieldController(robot, thresholds=math.inf)
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 1.0


@pytest.mark.parametrize("ramp", (0.1, 0.3))
def test_m_ramps_between_the_thresholds(loaded, ramp):
    """The default switch: m = smoothstep((Δ − CDF)/(wΔ)), the least over the obstacles."""
    robot = loaded["panda"]
    q, dq = robot.q_home, np.full(robot.nv, 0.1)
    obs = obstacles_near(robot, q, 3, seed=8)
    danger = robot.field(q, dq, obs)
    for frac in (-0.5, 0.0, 0.2, 0.5, 0.9, 1.0, 1.5):
        # Δ such that the worst obstacle sits at `frac` of the ramp below Δ.
        th = danger.max() / (1 - frac * ramp)
        ctrl = DangerFieldController(robot, thresholds=th, ramp=ramp)
        ctrl.torque(q, dq, obs)
        u = (th - danger) / (ramp * th)
        expect = min(float(np.clip(x, 0, 1) ** 2 * (3 - 2 * np.clip(x, 0, 1))) for x in u)
        assert math.isclose(ctrl.last_m, expect, rel_tol=1e-9, abs_tol=1e-12), (frac, ctrl.last_m)
        assert ctrl.last_status == ("ok" if ctrl.last_m == 1.0 else "suspended")
    # m is continuous in the danger: no jump between neighbouring thresholds.
    ms = []
    for th in np.linspace(danger.max() * 0.95, danger.max() / (1 - ramp) * 1.05, 400):
        ctrl = DangerFieldController(robot, thresholds=th, ramp=ramp)
        ctrl.torque(q, dq, obs)
        ms.append(ctrl.last_m)
    assert np.abs(np.diff(ms)).max() < 0.05
    assert ms[0] == 0.0 and ms[-1] == 1.0


def test_m_filter_is_first_order(loaded):
    robot = loaded["puma560"]
    q, dq = robot.q_home, np.zeros(6)
    obs = obstacles_near(robot, q, 1, seed=9)
    danger = float(robot.field(q, dq, obs)[0])
    tau_f, dt = 0.02, 1e-3
    ctrl = DangerFieldController(robot, thresholds=2 * danger, m_filter=tau_f, dt=dt, switch="step")
    ctrl.torque(q, dq, obs)
    assert ctrl.last_m == 1.0  # starts at the raw value
    ctrl.thresholds = danger / 2  # raw m drops to 0
    ms = []
    for _ in range(40):
        ctrl.torque(q, dq, obs)
        ms.append(ctrl.last_m)
        assert ctrl.last_m_raw == 0.0
    k = np.arange(1, 41)
    assert np.allclose(ms, np.exp(-k * dt / tau_f), rtol=1e-12)
    # dt per call overrides the constructor's; back up towards 1.
    ctrl.thresholds = 2 * danger
    m0 = ctrl.last_m
    ctrl.torque(q, dq, obs, dt=0.01)
    assert math.isclose(ctrl.last_m, 1 - (1 - m0) * math.exp(-0.01 / tau_f), rel_tol=1e-12)
    # The filtered m blends the two laws linearly.
    m = ctrl.last_m
    tau_mid = ctrl.torque(q, dq, obs, dt=1e-9)  # m stays put (within 1e-7)
    m = ctrl.last_m
    c1 = DangerFieldController(robot, thresholds=2 * danger, switch="step")
    c0 = DangerFieldController(robot, thresholds=danger / 2, switch="step")
    tau1, tau0 = c1.torque(q, dq, obs), c0.torque(q, dq, obs)
    assert np.allclose(tau_mid, m * tau1 + (1 - m) * tau0, rtol=1e-10, atol=1e-10)
    # Without a period the filter cannot run.
    no_dt = DangerFieldController(robot, m_filter=tau_f)
    with pytest.raises(ValueError, match="dt"):
        no_dt.torque(q, dq, obs)


# --------------------------------------------------------------------------
# bad input


@pytest.fixture(scope="module")
def ctrl_panda(loaded):
    return DangerFieldController(loaded["panda"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q=np.zeros(6)), r"q must have shape \(7,\), got \(6,\)"),
        (dict(q=np.zeros((7, 1))), r"q must have shape \(7,\)"),
        (dict(q=[0.0] * 6 + [math.nan]), r"q must be finite, got nan at index \(6,\)"),
        (dict(q=np.r_[np.zeros(6), math.nan]), r"q must be finite"),
        (dict(dq=np.zeros(8)), r"dq must have shape \(7,\), got \(8,\)"),
        (dict(dq=np.r_[math.inf, np.zeros(6)]), r"dq must be finite"),
        (dict(dq="fast"), r"dq must be an array of real numbers"),
        (
            dict(obstacles=np.zeros((2, 2))),
            r"obstacles must have shape \(N, 3\) or \(3,\), got \(2, 2\)",
        ),
        (dict(obstacles=[[0.5, 0.0, math.nan]]), r"obstacles must be finite"),
        (dict(obstacles=np.array([[0.5, 0.0, math.nan]])), r"obstacles must be finite"),
        (dict(radii=-0.1), r"radii must be >= 0"),
        (dict(radii=[0.1, 0.2]), r"radii must be a scalar or have shape \(1,\)"),
        (dict(x_desired=[0.1, 0.2]), r"x_desired must have shape \(3,\)"),
        (dict(dt=-1.0), r"dt must be a finite number > 0"),
    ],
)
def test_torque_input_errors(loaded, ctrl_panda, kwargs, match):
    robot = loaded["panda"]
    args = dict(q=robot.q_home, dq=np.zeros(7), obstacles=np.array([[0.4, 0.3, 0.5]]))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ctrl_panda.torque(**args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(k_F=-1.0), "k_F must be a finite number >= 0"),
        (dict(k_F=math.nan), "k_F"),
        (dict(gamma=0.5), "gamma must be >= 1"),
        (dict(k1=-1.0), "k1 must be >= 0"),
        (dict(kp=-1.0), "kp must be >= 0"),
        (dict(kp=[1.0, 2.0]), r"kp must be a scalar or have shape \(3,\)"),
        (dict(damping=math.inf), "damping"),
        (dict(thresholds=[[1.0]]), "thresholds must be a scalar or have shape"),
        (dict(thresholds=-1.0), r"thresholds must be > 0 \(inf allowed\), got -1.0"),
        (dict(thresholds=0.0), r"thresholds must be > 0"),
        (dict(thresholds=[20.0, 0.0]), r"thresholds must be > 0"),
        (dict(thresholds=math.nan), "thresholds must be > 0"),
        (dict(switch="bang"), r"switch must be one of \('ramp', 'step'\), got 'bang'"),
        (dict(ramp=1.0), r"ramp must be in \(0, 1\), got 1.0"),
        (dict(ramp=0.0), "ramp must be a finite number > 0"),
        (dict(k2=1e300, gamma=1e300), "k2 \\* gamma must be finite"),
        (dict(speed_scaling=True), "speed_scaling needs a trajectory"),
        (dict(trajectory=42), "trajectory must be callable"),
        (dict(speed_rate=0.0), "speed_rate must be a finite number > 0"),
        (dict(m_filter=-0.1), "m_filter must be a finite number > 0"),
        (dict(weighting="arc"), "weighting"),
        (dict(x_desired=[0.0, 1.0]), r"x_desired must have shape \(3,\)"),
    ],
)
def test_constructor_errors(loaded, kwargs, match):
    with pytest.raises(ValueError, match=match):
        DangerFieldController(loaded["panda"], **kwargs)


def test_thresholds_fix_the_number_of_obstacles(loaded):
    robot = loaded["panda"]
    ctrl = DangerFieldController(robot, thresholds=[20.0, 30.0])
    with pytest.raises(ValueError, match=r"obstacles must number 2 \(one per threshold\), got 3"):
        ctrl.torque(robot.q_home, np.zeros(7), np.zeros((3, 3)) + 0.5)


def test_robot_by_name_and_bad_robot():
    ctrl = DangerFieldController("ur5")
    assert ctrl.robot.name == "ur5" and "ur5" in repr(ctrl)
    with pytest.raises(ValueError, match="unknown robot"):
        DangerFieldController("r2d2")
    with pytest.raises(TypeError, match="Robot"):
        DangerFieldController(42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(radii=np.array([-0.1])), r"radii must be >= 0"),
        (dict(radii=np.array([math.nan])), r"radii must be finite"),
        (
            dict(obstacles=np.array([[0.5, math.inf, 0.0]]), radii=np.array([0.1])),
            r"obstacles must be finite",
        ),
        (dict(q=np.r_[math.inf, np.zeros(6)], radii=np.array([0.1])), r"q must be finite"),
        (dict(dq=np.r_[np.zeros(6), math.nan], radii=np.array([0.1])), r"dq must be finite"),
    ],
)
def test_fast_path_input_errors_name_the_input(loaded, kwargs, match):
    """float64 arrays skip the up-front finiteness checks; errors still name the input."""
    robot = loaded["panda"]
    ctrl = DangerFieldController(robot)
    args = dict(q=robot.q_home, dq=np.zeros(7), obstacles=np.array([[0.4, 0.3, 0.5]]))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ctrl.torque(**args)
    # A failed call changes no state: the default target is taken at the next good call.
    assert ctrl.x_desired is None
    ctrl.torque(robot.q_home, np.zeros(7), np.array([[0.4, 0.3, 0.5]]))
    assert np.allclose(ctrl.x_desired, robot.tool_point(robot.q_home), atol=1e-15)


def test_gains_are_settable(loaded):
    robot = loaded["panda"]
    q, dq = next(states(robot, 1, seed=11))
    target = robot.tool_point(q) + [0.02, 0.0, -0.01]
    a = DangerFieldController(robot, kp=50.0, kd=[5.0, 6.0, 7.0], x_desired=target)
    b = DangerFieldController(robot, x_desired=target)
    b.kp, b.kd = 50.0, [5.0, 6.0, 7.0]
    assert b.kp.shape == (3,) and b.kd.tolist() == [5.0, 6.0, 7.0]
    assert np.array_equal(a.torque(q, dq), b.torque(q, dq))
    with pytest.raises(ValueError, match="kp must be >= 0"):
        b.kp = -1.0


def test_core_chain_subtask_rejects_bad_shapes():
    from dangerfield import _core

    chain = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    jac = np.zeros((6, 2))
    ps, ss = np.ones((3, 2)), np.ones((2, 2))
    obs = Obstacles.points([[0.5, 1.0, 0.0]]).rows
    args = [obs, None, chain, np.zeros(2), jac, np.zeros(2), None, ps, ss, 1.0, 1.0, 1.0, 1.0, 0]
    with pytest.raises(ValueError, match="at least 2 points"):
        _core.chain_subtask(*args[:2], chain[:1], np.zeros(0), *args[4:])
    out = _core.chain_subtask(*args)
    assert [a.shape for a in out] == [
        (1, 3),
        (1, 3),
        (1,),
        (1,),
        (1,),
        (1, 3),
        (1,),
        (1,),
        (1,),
        (1,),
        (1, 2, 3),
        (2,),
    ]
    for i, bad, match in [
        (0, np.zeros((1, 3)), r"obstacles must have shape \(N, 13\), got \(1, 3\)"),
        (0, np.r_[obs[0, :12], -1.0][None], "obstacle 0: the obstacle's radius must be"),
        (1, np.zeros((2, 3)), "warm starts must have one row per obstacle"),
        (3, np.zeros(3), r"link_radii must have shape \(2,\)"),
        (3, np.array([0.0, -1.0]), "link_radii must be >= 0, got -1.0"),
        (4, np.zeros((5, 2)), r"jacobian must have shape \(6, nv\)"),
        (5, np.zeros(3), "dq must have one entry per Jacobian column"),
        (6, np.array([0.0, math.nan]), "dq_nominal must be finite"),
        (7, np.ones((2, 2)), r"point_support must have shape \(3, 2\)"),
        (8, np.ones((3, 2)), r"segment_support must have shape \(2, 2\)"),
        (9, -1.0, "k_F must be"),
        (10, math.nan, "k1 must be"),
        (13, 7, "weighting must be"),
    ]:
        bad_args = list(args)
        bad_args[i] = bad
        with pytest.raises(ValueError, match=match):
            _core.chain_subtask(*bad_args)


@pytest.mark.parametrize("name", NAMES)
def test_subtask_torque_adds_no_tool_acceleration_with_m_1_1e_10(loaded, name):
    """The controller's own output: with m = 1, J M⁻¹ (τ − τ|k_F=0) = 0."""
    robot = loaded[name]
    for i, (q, dq) in enumerate(states(robot, 3, seed=31)):
        obs = obstacles_near(robot, q, 3, seed=60 + i)
        target = robot.tool_point(q) + [0.01, 0.0, -0.01]
        on = DangerFieldController(robot, k_F=3.0, thresholds=math.inf, x_desired=target)
        off = DangerFieldController(robot, k_F=0.0, thresholds=math.inf, x_desired=target)
        tau_on, tau_off = on.torque(q, dq, obs), off.torque(q, dq, obs)
        assert on.last_m == 1.0
        tm = on.task_model(q, dq)
        diff = tau_on - tau_off
        assert np.linalg.norm(on.last_tau_subtask) > 1.0
        acc = tm.J @ np.linalg.solve(tm.M, diff)
        free = tm.J @ np.linalg.solve(tm.M, on.last_tau_subtask)
        assert np.abs(acc).max() < 1e-10 * np.abs(free).max()


def test_a_controller_built_on_one_thread_steps_on_another():
    """The Rust controller is not tied to the thread that built it: a control
    loop's own thread steps it (and drops it) with the torques of the main
    thread's twin."""
    import threading

    robot = robots.load("panda")
    rng = np.random.default_rng(8)
    obstacles = Obstacles.spheres([[0.4, 0.2, 0.5]], 0.05, v=[[-0.3, 0.0, 0.0]])
    states_ = [(robot.q_home + 0.2 * rng.normal(size=7), rng.normal(size=7)) for _ in range(20)]
    here = DangerFieldController(robot, thresholds=5.0, k_F=0.3)
    there = [DangerFieldController(robot, thresholds=5.0, k_F=0.3)]
    out, errors = [], []

    def loop():
        try:
            out.extend(there[0].torque(q, dq, obstacles) for q, dq in states_)
            there.clear()  # the last reference: dropped on this thread
        except BaseException as exc:  # noqa: BLE001 (reported below)
            errors.append(exc)

    worker = threading.Thread(target=loop)
    worker.start()
    worker.join()
    assert not errors and not there
    for (q, dq), tau in zip(states_, out):
        np.testing.assert_array_equal(here.torque(q, dq, obstacles), tau)
