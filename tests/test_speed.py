"""The static/kinetic split of the field, the speed scale, trajectories and the
controller's speed scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dangerfield as df
from dangerfield import robots
from dangerfield.control import DangerFieldController
from dangerfield.obstacles import Obstacles
from dangerfield.trajectory import Trajectory, stroke


def random_links(rng, n):
    r_a = rng.normal(size=(n, 3))
    r_b = r_a + rng.normal(size=(n, 3))
    return r_a, rng.normal(size=(n, 3)), r_b, rng.normal(size=(n, 3))


@pytest.mark.parametrize("weighting", ("parameter", "length"))
def test_the_field_splits_into_static_and_kinetic_parts_1e_12(weighting):
    """S + s K is the field at velocities scaled by s, for every s ≥ 0."""
    rng = np.random.default_rng(0)
    kw = dict(k1=1.3, k2=0.7, gamma=1.6, weighting=weighting)
    for _ in range(20):
        links = random_links(rng, int(rng.integers(1, 8)))
        pts = rng.normal(size=(int(rng.integers(1, 30)), 3)) * 2
        S, K = df.field_parts(pts, *links, **kw)
        total = df.cumulative_field(pts, *links, **kw)
        np.testing.assert_allclose(S + K, total, rtol=1e-12)
        static = df.cumulative_field(pts, *links, **{**kw, "k2": 0.0})
        np.testing.assert_allclose(S, static, rtol=1e-15)
        r_a, v_a, r_b, v_b = links
        for s in (0.0, 0.25, 1.0, 3.5):
            scaled = df.cumulative_field(pts, r_a, s * v_a, r_b, s * v_b, **kw)
            np.testing.assert_allclose(S + s * K, scaled, rtol=1e-12, atol=1e-12 * np.abs(S).max())


def test_field_parts_single_point_and_singular_point():
    r_a, v_a, r_b, v_b = [[0.0, 0, 0]], [[0.0, 1, 0]], [[1.0, 0, 0]], [[0.0, 2, 0]]
    S, K = df.field_parts([0.5, 0.5, 0.0], r_a, v_a, r_b, v_b)
    assert isinstance(S, float) and isinstance(K, float) and S > 0
    S, K = df.field_parts([[0.5, 0.0, 0.0], [0.5, 1.0, 0.0]], r_a, v_a, r_b, v_b)
    assert S[0] == math.inf and K[0] == 0.0 and math.isfinite(S[1])
    with pytest.raises(ValueError, match=r"points must have shape"):
        df.field_parts(np.zeros((2, 2)), r_a, v_a, r_b, v_b)
    with pytest.raises(ValueError, match="gamma must be >= 1"):
        df.field_parts([0.5, 0.5, 0.0], r_a, v_a, r_b, v_b, gamma=0.5)


def test_speed_scale_keeps_the_danger_at_the_threshold_1e_12():
    rng = np.random.default_rng(1)
    r_a, v_a, r_b, v_b = random_links(rng, 5)
    pts = rng.normal(size=(200, 3)) * 2
    S, K = df.field_parts(pts, r_a, v_a, r_b, v_b)
    th = float(np.median(S + K))
    s = df.speed_scale(pts, r_a, v_a, r_b, v_b, threshold=th)
    assert np.all((0 <= s) & (s <= 1))
    scaled = np.array(
        [df.cumulative_field(p, r_a, si * v_a, r_b, si * v_b) for p, si in zip(pts, s)]
    )
    inner = (s > 0) & (s < 1)
    assert inner.sum() > 10
    np.testing.assert_allclose(scaled[inner], th, rtol=1e-12)  # exactly at Δ
    assert np.all(scaled[s == 1] <= th * (1 + 1e-12)) or np.all(K[s == 1] <= 0)
    assert np.all(S[s == 0] >= th)  # slowing down to a stop is not enough there
    np.testing.assert_array_equal(s[K <= 0], 1.0)  # moving away never needs slowing
    assert isinstance(df.speed_scale(pts[0], r_a, v_a, r_b, v_b, threshold=th), float)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="threshold must be a finite number > 0"):
            df.speed_scale(pts, r_a, v_a, r_b, v_b, threshold=bad)


# --------------------------------------------------------------------------
# trajectories


def test_stroke_is_a_minimum_jerk_back_and_forth():
    a, b = np.array([0.3, -0.2, 0.5]), np.array([0.3, 0.2, 0.5])
    tr = stroke(a, b, period=2.4, cycles=2, hold=0.3)
    assert tr.duration == pytest.approx(6.0)
    taus = np.linspace(0, 6, 6001)
    xs = np.array([tr(t)[0] for t in taus])
    vs = np.array([tr(t)[1] for t in taus])
    acc = np.array([tr(t)[2] for t in taus])
    np.testing.assert_allclose(xs[0], a, atol=1e-15)
    np.testing.assert_allclose(xs[-1], a, atol=1e-12)
    np.testing.assert_allclose(tr(1.2)[0], b, atol=1e-12)
    speed = np.linalg.norm(vs, axis=1)
    assert speed.max() == pytest.approx(1.875 * 0.4 / 1.2, rel=1e-6)
    # The derivatives are the derivatives (central differences).
    h = taus[1] - taus[0]
    np.testing.assert_allclose(np.gradient(xs, h, axis=0)[1:-1], vs[1:-1], atol=2e-5)
    # (the jerk jumps where a leg meets a rest: leave those samples out)
    smooth = np.ones(len(taus), bool)
    for edge in np.arange(0, 6.01, 1.5):
        for e in (edge, edge + 1.2):
            smooth[np.abs(taus - e) < 2.5 * h] = False
    smooth[[0, -1]] = False
    np.testing.assert_allclose(np.gradient(vs, h, axis=0)[smooth], acc[smooth], atol=1e-4)
    # After its duration the trajectory holds its end, at rest.
    x, v, ddx = tr(100.0)
    np.testing.assert_allclose(x, a, atol=1e-12)
    assert np.all(v == 0) and np.all(ddx == 0)
    for kw, match in [
        (dict(period=0.0), "period must be"),
        (dict(cycles=-1.0), "cycles must be"),
        (dict(hold=-0.1), "hold must be"),
    ]:
        args = dict(period=2.0, cycles=1.0, hold=0.0)
        args.update(kw)
        with pytest.raises(ValueError, match=match):
            stroke(a, b, **args)


def test_sampled_trajectories_interpolate():
    t = np.linspace(0, 2, 41)
    x = np.column_stack([np.sin(t), np.cos(t), t**2])
    dx = np.column_stack([np.cos(t), -np.sin(t), 2 * t])
    tr = Trajectory.from_samples(t, x, dx)
    for tau in (0.0, 0.33, 1.0, 1.71):
        p, v, _ = tr(tau)
        np.testing.assert_allclose(p, [np.sin(tau), np.cos(tau), tau**2], atol=1e-6)
        np.testing.assert_allclose(v, [np.cos(tau), -np.sin(tau), 2 * tau], atol=1e-4)
    with pytest.raises(ValueError, match="t must start at 0 and increase strictly"):
        Trajectory.from_samples(t[::-1], x)
    with pytest.raises(ValueError, match=r"x must have shape \(41, 3\)"):
        Trajectory.from_samples(t, x[:, :2])


def test_sample_is_the_call_as_nine_floats():
    """The controller's per-period sample: (x, x', x'') of the call, flattened,
    for a stroke, a sampled trajectory and a user's function, before, inside
    and after the duration."""
    t = np.linspace(0, 2, 21)
    x = np.column_stack([np.sin(t), np.cos(t), t**2])
    kinds = [
        stroke([0.3, -0.2, 0.5], [0.3, 0.2, 0.5], period=2.4, cycles=1, hold=0.2),
        Trajectory.from_samples(t, x),
        Trajectory(lambda tau: ([tau, 0.0, 1.0], [1.0, 0.0, 0.0], np.zeros(3)), duration=2.0),
    ]
    for tr in kinds:
        for tau in (-1.0, 0.0, 0.37, 1.3, tr.duration, 50.0):
            s = tr.sample(tau)
            assert isinstance(s, tuple) and len(s) == 9
            assert all(type(v) is float for v in s)
            assert s == tuple(np.concatenate(tr(tau)).tolist())
    # At rest at the end, on the end point.
    end = kinds[2].sample(10.0)
    assert end == (2.0, 0.0, 1.0) + (0.0,) * 6


@pytest.mark.parametrize(
    "f, match",
    [
        (lambda tau: (np.zeros(3), np.zeros(3)), r"must return \(x, dx, ddx\)"),
        (lambda tau: (np.zeros(2), np.zeros(3), np.zeros(3)), r"returned x of shape \(2,\)"),
        (lambda tau: (np.zeros(3), np.full(3, np.nan), np.zeros(3)), "non-finite dx"),
        (lambda tau: None, r"must return \(x, dx, ddx\)"),
    ],
)
def test_a_bad_trajectory_is_a_value_error(f, match):
    robot = robots.load("panda")
    ctrl = DangerFieldController(robot, trajectory=f, dt=1e-3)
    with pytest.raises(ValueError, match=match):
        ctrl.torque(robot.q_home, np.zeros(robot.nv))


# --------------------------------------------------------------------------
# the controller on a trajectory


def _run(robot, ctrl, steps, obstacles=None, dt=1e-3):
    import pinocchio as pin

    data = robot.model.createData()
    q, dq = robot.q_home.copy(), np.zeros(robot.nv)
    log = []
    for _ in range(steps):
        tau = ctrl.torque(q, dq, obstacles)
        log.append(
            (
                ctrl.last_tau,
                ctrl.last_s,
                ctrl.last_s_target,
                np.linalg.norm(ctrl.last_x_error),
                ctrl.last_m,
            )
        )
        dq = dq + dt * pin.aba(robot.model, data, q, dq, tau)
        q = pin.integrate(robot.model, q, dq * dt)
    return np.array(log)


def test_the_controller_tracks_a_trajectory_with_feed_forward():
    robot = robots.load("panda")
    x0 = robot.tool_point(robot.q_home)
    tr = stroke(x0, x0 + [0.0, 0.3, 0.0], period=2.0, cycles=1)
    ctrl = DangerFieldController(robot, trajectory=tr, dt=1e-3)
    log = _run(robot, ctrl, 1500)
    np.testing.assert_allclose(log[:, 0], np.arange(1, 1501) * 1e-3, rtol=1e-12)  # τ = t
    assert np.all(log[:, 1] == 1.0)
    assert log[:, 3].max() < 1e-3  # within 1 mm at 0.28 m/s peak: the feed-forward works
    # Without feed-forward (a moving set point) the lag is far larger.
    ctrl2 = DangerFieldController(robot, dt=1e-3)
    import pinocchio as pin

    data = robot.model.createData()
    q, dq = robot.q_home.copy(), np.zeros(robot.nv)
    worst = 0.0
    for k in range(1500):
        xd = tr(k * 1e-3)[0]
        tau = ctrl2.torque(q, dq, x_desired=xd)
        worst = max(worst, np.linalg.norm(ctrl2.last_x_error))
        dq = dq + 1e-3 * pin.aba(robot.model, data, q, dq, tau)
        q = pin.integrate(robot.model, q, dq * 1e-3)
    assert worst > 10 * log[:, 3].max()


def test_an_imposed_speed_scale_runs_the_clock_slower():
    robot = robots.load("panda")
    x0 = robot.tool_point(robot.q_home)
    tr = stroke(x0, x0 + [0.0, 0.3, 0.0], period=2.0, cycles=1)
    ctrl = DangerFieldController(robot, trajectory=tr, dt=1e-3)
    q, dq = robot.q_home, np.zeros(robot.nv)
    for _ in range(10):
        ctrl.torque(q, dq, speed_scale=0.5)
    assert ctrl.last_tau == pytest.approx(10 * 0.5e-3, rel=1e-12) and ctrl.last_s == 0.5
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match="speed_scale must be in"):
            ctrl.torque(q, dq, speed_scale=bad)
    with pytest.raises(ValueError, match="x_desired cannot be given"):
        ctrl.torque(q, dq, x_desired=x0)
    ctrl.reset()
    assert ctrl.last_tau == 0.0 and ctrl.last_s == 1.0


def test_speed_scaling_slows_down_near_a_person_rate_limited():
    robot = robots.load("panda")
    x0 = robot.tool_point(robot.q_home)
    tr = stroke(x0, x0 + [0.0, -0.4, 0.0], period=2.4, cycles=1)
    person = Obstacles.spheres(x0 + [0.0, -0.2, 0.0] + [0.33, 0.0, 0.0], 0.1)
    kw = dict(thresholds=20.0, k1=1.0, k2=1.0, k_F=0.2, trajectory=tr, dt=1e-3)
    fast = DangerFieldController(robot, **kw)
    slow = DangerFieldController(robot, speed_scaling=True, speed_rate=2.0, **kw)
    log_fast = _run(robot, fast, 1500, person)
    log_slow = _run(robot, slow, 1500, person)
    s = log_slow[:, 1]
    assert s.min() < 0.8  # it slows down ...
    assert np.abs(np.diff(s)).max() <= 2.0 * 1e-3 * (1 + 1e-12)  # ... no faster than the rate
    assert np.all(log_slow[:, 2] <= 1.0) and np.all(log_slow[:, 2] >= 0.0)
    assert log_slow[-1, 0] < log_fast[-1, 0]  # the path is behind
    # The speed target is s* of the kinetic split: S + K_o + s K₁ = Δ_s.
    th = slow.speed_threshold
    assert th == pytest.approx(0.8 * 20.0)
