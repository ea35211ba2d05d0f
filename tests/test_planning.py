"""Danger-aware motion planning on OMPL (issue 15).

Acceptance, on the "arm" scene of the Puma 560 and the Panda (a person's arm
of capsules in front of the robot, start and goal on either side of it),
with fixed seeds and iteration budgets: the danger-aware path's peak danger
at least 30 % below the length-optimal path's, its length at most 1.5 times
it, and no contact and no joint limit crossed at any state of a dense
re-check. The objective's motion cost against an independent dense sampling
of the motion with the core's single-state field; the kinetic part's
asymmetry; the same seed giving the same path; bad input.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy.integrate import simpson

import dangerfield as df
from dangerfield import cli, human, planning, robots
from dangerfield.obstacles import Obstacles

ROBOTS = ("puma560", "panda")
#: Planner iterations of the acceptance runs (each path; same for both).
ITERATIONS = {"puma560": 1500, "panda": 3000}
SEED = 2


@pytest.fixture(scope="module")
def loaded():
    return {name: robots.load(name) for name in ROBOTS}


@pytest.fixture(scope="module")
def acceptance(loaded):
    out = {}
    for name in ROBOTS:
        robot = loaded[name]
        sc = planning.scene(robot)
        out[name] = planning.compare(
            robot,
            sc.q_start,
            sc.q_goal,
            sc.obstacles,
            iterations=ITERATIONS[name],
            time_limit=600.0,
            seed=SEED,
        )
    return out


def dense_states(vertices, step):
    """The polyline through the vertices, sampled at most ``step`` apart."""
    out = [vertices[:1]]
    for a, b in zip(vertices[:-1], vertices[1:]):
        m = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (np.arange(1, m + 1) / m)[:, None] * (b - a))
    return np.concatenate(out)


def sample_points(obstacles, t):
    """Independent of planning.py: the axis points (ends, middles) of the
    obstacles at time t and their velocities, duplicates dropped."""
    moved = obstacles.moved(t)
    pts, vel = [], []
    for j in range(len(moved)):
        a, b, va, vb = moved.a[j], moved.b[j], moved.va[j], moved.vb[j]
        for s in (0.0, 0.5, 1.0) if np.any(a != b) else (0.0,):
            p, v = a + s * (b - a), va + s * (vb - va)
            if not any(np.array_equal(p, q) and np.array_equal(v, u) for q, u in zip(pts, vel)):
                pts.append(p)
                vel.append(v)
    return np.array(pts), np.array(vel)


def danger_by_single_calls(robot, obstacles, q, dq, t, **params):
    """The danger of one state: the field of the robot's motion relative to
    each sample point, one point at a time, summed."""
    r_a, v_a, r_b, v_b = robot.segments(q, dq)
    pts, vel = sample_points(obstacles, t)
    return sum(
        df.cumulative_field(p, r_a, v_a - u, r_b, v_b - u, **params) for p, u in zip(pts, vel)
    )


def dense_integral(robot, obstacles, q1, q2, speed, t1=0.0, n=4001, **params):
    """∫ D dt over the motion q1 → q2 at joint speed ``speed``: composite
    Simpson on n samples, each from single-point calls."""
    length = float(np.linalg.norm(q2 - q1))
    T = length / speed
    dq = (q2 - q1) * (speed / length)
    s = np.linspace(0.0, 1.0, n)
    D = [
        danger_by_single_calls(robot, obstacles, q1 + si * (q2 - q1), dq, t1 + si * T, **params)
        for si in s
    ]
    return simpson(D, x=s * T)


# --------------------------------------------------------------------------
# acceptance


@pytest.mark.parametrize("name", ROBOTS)
def test_the_danger_aware_path_lowers_the_peak_danger(acceptance, name):
    result, baseline, summary = acceptance[name]
    assert result.peak_danger <= 0.7 * baseline.peak_danger, summary
    assert result.length <= 1.5 * baseline.length, summary
    # The straight motion would hit the hand: the baseline goes round it, close.
    sc = planning.scene(name)
    assert baseline.length > np.linalg.norm(np.subtract(sc.q_goal, sc.q_start))
    assert result.distance.min() > 2 * baseline.distance.min()


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("which", [0, 1], ids=["danger-aware", "baseline"])
def test_paths_are_valid_at_every_state_of_a_dense_recheck(acceptance, loaded, name, which):
    robot = loaded[name]
    res = acceptance[name][which]
    sc = planning.scene(robot)
    np.testing.assert_array_equal(res.vertices[0], sc.q_start)
    np.testing.assert_array_equal(res.vertices[-1], sc.q_goal)
    q = dense_states(res.vertices, 0.002)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    assert np.all(q >= lo) and np.all(q <= hi)
    least = min(float(robot.distances(qk, sc.obstacles).min()) for qk in q)
    assert least > 0.0
    assert res.distance.min() > 0.0


@pytest.mark.parametrize("name", ROBOTS)
def test_profile_and_integral_recompute_independently(acceptance, loaded, name):
    robot = loaded[name]
    res = acceptance[name][0]
    sc = planning.scene(robot)
    for k in np.linspace(0, len(res.t) - 1, 9).round().astype(int):
        ref = danger_by_single_calls(robot, sc.obstacles, res.q[k], res.dq[k], res.t[k])
        assert res.danger[k] == pytest.approx(ref, rel=1e-12)
        assert res.static[k] + res.kinetic[k] == pytest.approx(res.danger[k], rel=1e-12)
    speed = np.linalg.norm(res.dq[:-1], axis=1)
    np.testing.assert_allclose(speed, res.speed, rtol=1e-12)
    np.testing.assert_allclose(np.diff(res.t), np.linalg.norm(np.diff(res.q, axis=0), axis=1))
    assert res.peak_danger == res.danger.max()
    # The integral along the path: the vertices' motions, densely sampled.
    t_vertex = np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(res.vertices, axis=0), axis=1))]
    )
    ref = sum(
        dense_integral(robot, sc.obstacles, a, b, res.speed, t1=t, n=801)
        for a, b, t in zip(res.vertices[:-1], res.vertices[1:], t_vertex)
    )
    assert res.integrated_danger == pytest.approx(ref, rel=1e-6)


def test_the_summary_has_the_issue_keys(acceptance):
    _, _, summary = acceptance["puma560"]
    for key in (
        "planner",
        "seed",
        "planning_time",
        "length",
        "peak_danger",
        "integrated_danger",
        "length_baseline",
        "peak_danger_baseline",
        "integrated_danger_baseline",
    ):
        assert key in summary
    assert summary["planner"] == "RRTstar" and summary["seed"] == SEED


# --------------------------------------------------------------------------
# the objective


def motions(robot):
    """Valid motions of the arm scene (no contact at 200 states each): the
    two that pass nearest the arm among random ones around the straight
    motion's middle, and the approach from the start."""
    sc = planning.scene(robot)
    q0, q1 = np.array(sc.q_start), np.array(sc.q_goal)
    mid = 0.5 * (q0 + q1)
    rng = np.random.default_rng(3)
    found = []
    for _ in range(40):
        a = mid + rng.normal(scale=0.3, size=robot.nq)
        b = a + rng.normal(scale=0.5, size=robot.nq)
        lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        if np.any(np.minimum(a, b) < lo) or np.any(np.maximum(a, b) > hi):
            continue
        d = min(
            robot.distances(a + s * (b - a), sc.obstacles).min() for s in np.linspace(0, 1, 200)
        )
        if d > 0:
            found.append((d, a, b))
    found.sort(key=lambda x: x[0])
    assert len(found) >= 2 and found[0][0] < 0.1
    return sc, [(a, b) for _, a, b in found[:2]] + [(q0, q0 + 0.4 * (q1 - q0))]


@pytest.mark.parametrize("name", ROBOTS)
def test_motion_cost_equals_dense_sampling(loaded, name):
    robot = loaded[name]
    sc, ms = motions(robot)
    params = dict(k1=1.2, k2=0.8, gamma=1.5)
    obj = planning.DangerObjective(robot, sc.obstacles, speed=0.7, length_weight=0.3, **params)
    for a, b in ms:
        ref = dense_integral(robot, sc.obstacles, a, b, 0.7, **params)
        ref += 0.3 * np.linalg.norm(b - a)
        assert obj.motion_cost(a, b) == pytest.approx(ref, rel=1e-6)
    # Through OMPL's interface too.
    space = obj.getSpaceInformation().getStateSpace()
    a, b = ms[0]
    cost = obj.motionCost(planning._state(space, a), planning._state(space, b)).value()
    assert cost == obj.motion_cost(a, b)


def test_motion_cost_with_moving_obstacles(loaded):
    """A person stepping back from the robot: the danger is taken where the arm
    is when each state is reached, for the motion relative to it."""
    robot = loaded["puma560"]
    sc, ms = motions(robot)
    v = np.array([0.12, 0.05, 0.0])
    arm = sc.obstacles
    walking = Obstacles(arm.a, arm.b, arm.radius, va=np.tile(v, (3, 1)), vb=np.tile(v, (3, 1)))
    q0 = np.array(sc.q_start)
    obj = planning.DangerObjective(robot, walking, start=q0)
    still = planning.DangerObjective(robot, arm, start=q0)
    for a, b in ms[:3]:
        t1 = float(np.linalg.norm(a - q0))  # the search's arrival time at speed 1
        assert obj.time_of(a) == pytest.approx(t1)
        ref = dense_integral(robot, walking, a, b, 1.0, t1=t1)
        assert obj.motion_cost(a, b) == pytest.approx(ref, rel=1e-6)
        assert obj.motion_cost(a, b) != pytest.approx(still.motion_cost(a, b), rel=1e-3)


@pytest.mark.parametrize("name", ROBOTS)
def test_a_motion_towards_the_arm_costs_more_than_its_reverse(loaded, name):
    robot = loaded[name]
    sc = planning.scene(robot)
    q0, q1 = np.array(sc.q_start), np.array(sc.q_goal)
    far, near = q0, q0 + 0.45 * (q1 - q0)  # the tool approaches the hand
    d_far = robot.distances(far, sc.obstacles).min()
    d_near = robot.distances(near, sc.obstacles).min()
    assert d_near < d_far
    obj = planning.DangerObjective(robot, sc.obstacles)
    towards, away = obj.motion_cost(far, near), obj.motion_cost(near, far)
    assert towards > away
    # The static part is the same both ways: without k2 the costs agree.
    static = planning.DangerObjective(robot, sc.obstacles, k2=0.0)
    assert static.motion_cost(far, near) == pytest.approx(static.motion_cost(near, far), rel=1e-12)
    # And the difference is the kinetic part's: twice its direction term (I3).
    k = planning.DangerObjective(robot, sc.obstacles, k1=0.0)
    assert towards - away == pytest.approx(k.motion_cost(far, near) - k.motion_cost(near, far))
    assert not obj.isSymmetric()


# --------------------------------------------------------------------------
# determinism and planners


def test_the_same_seed_gives_the_same_path(loaded):
    robot = loaded["puma560"]
    sc = planning.scene(robot)
    args = (robot, sc.q_start, sc.q_goal, sc.obstacles)
    kw = dict(iterations=150, time_limit=600.0)
    a = planning.plan(*args, seed=3, **kw)
    b = planning.plan(*args, seed=3, **kw)
    c = planning.plan(*args, seed=4, **kw)
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.danger.tobytes() == b.danger.tobytes()
    assert a.vertices.shape != c.vertices.shape or not np.array_equal(a.vertices, c.vertices)


@pytest.mark.parametrize("planner", [p for p in planning.PLANNERS if p != "RRTstar"])
def test_other_planners_give_valid_paths(loaded, planner):
    robot = loaded["puma560"]
    sc = planning.scene(robot)
    try:
        res = planning.plan(
            robot, sc.q_start, sc.q_goal, sc.obstacles, planner=planner, time_limit=4.0
        )
    except planning.NoSolutionError as exc:
        assert planner in str(exc)
        return
    assert res.planner == planner
    q = dense_states(res.vertices, 0.005)
    assert min(float(robot.distances(qk, sc.obstacles).min()) for qk in q) > 0.0


def test_a_user_objective_goes_to_plan(loaded):
    robot = loaded["puma560"]
    sc = planning.scene(robot)
    si = planning.space_information(robot, sc.obstacles, start=sc.q_start)
    obj = planning.DangerObjective(
        robot, sc.obstacles, space_information=si, length_weight=5.0, start=sc.q_start
    )
    res = planning.plan(
        robot, sc.q_start, sc.q_goal, sc.obstacles, objective=obj, iterations=200, time_limit=60
    )
    assert res.length > 0 and obj.evaluations > 0


def test_no_solution_within_the_budget_is_an_error(loaded):
    robot = loaded["puma560"]
    sc = planning.scene(robot)
    with pytest.raises(planning.NoSolutionError, match="found no path"):
        planning.plan(robot, sc.q_start, sc.q_goal, sc.obstacles, iterations=1)


# --------------------------------------------------------------------------
# bad input


def test_bad_input_names_the_argument(loaded):
    robot = loaded["puma560"]
    sc = planning.scene(robot)
    qs, qg, obs = np.array(sc.q_start), np.array(sc.q_goal), sc.obstacles
    out = qs.copy()
    out[1] = 4.5
    with pytest.raises(ValueError, match=r"q_start is outside the joint limits: joint 2 is 4\.5"):
        planning.plan(robot, out, qg, obs)
    with pytest.raises(ValueError, match=r"q_goal is outside the joint limits"):
        planning.plan(robot, qs, out, obs)
    with pytest.raises(ValueError, match=r"q_goal must have shape \(6,\), got \(5,\)"):
        planning.plan(robot, qs, qg[:5], obs)
    with pytest.raises(ValueError, match="q_start must be finite"):
        planning.plan(robot, np.full(6, np.nan), qg, obs)
    mid = 0.5 * (qs + qg)
    hand = human.arm(*(robot.tool_point(mid) + [0.0, 0.0, z] for z in (0.3, 0.2, 0.1, 0.0)))
    with pytest.raises(ValueError, match="q_goal is in contact with the obstacles"):
        planning.plan(robot, qs, mid, hand)
    with pytest.raises(ValueError, match="q_start is in contact with the obstacles"):
        planning.plan(robot, mid, qg, hand)
    with pytest.raises(ValueError, match=r"planner must be one of RRTstar, .*got 'RRT'"):
        planning.plan(robot, qs, qg, obs, planner="RRT")
    with pytest.raises(ValueError, match="planner 'PRMstar' is not available"):
        planning.plan(robot, qs, qg, obs, planner="PRMstar")
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="time_limit must be a finite number > 0"):
            planning.plan(robot, qs, qg, obs, time_limit=bad)
        with pytest.raises(ValueError, match="speed must be a finite number > 0"):
            planning.plan(robot, qs, qg, obs, speed=bad)
        with pytest.raises(ValueError, match="speed must be a finite number > 0"):
            planning.DangerObjective(robot, obs, speed=bad)
    with pytest.raises(ValueError, match="time_limit must be a positive number, got 'soon'"):
        planning.plan(robot, qs, qg, obs, time_limit="soon")
    with pytest.raises(ValueError, match="seed must be an integer >= 1, got 0"):
        planning.plan(robot, qs, qg, obs, seed=0)
    with pytest.raises(ValueError, match="iterations must be an integer >= 1"):
        planning.plan(robot, qs, qg, obs, iterations=0)
    with pytest.raises(ValueError, match="objective must be 'danger', 'length'"):
        planning.plan(robot, qs, qg, obs, objective="safety")
    with pytest.raises(ValueError, match="k1 must be >= 0"):
        planning.DangerObjective(robot, obs, k1=-1.0)
    with pytest.raises(ValueError, match="length_weight must be a finite number >= 0"):
        planning.DangerObjective(robot, obs, length_weight=-1.0)
    with pytest.raises(ValueError, match="scene must be one of arm"):
        planning.scene(robot, "kitchen")


# --------------------------------------------------------------------------
# the command line


def test_cli_plan_writes_the_set(tmp_path, capsys):
    out = tmp_path / "plan"
    code = cli.main(
        [
            "plan",
            "--robot",
            "puma560",
            "--iterations",
            "120",
            "--seed",
            "2",
            "--out",
            str(out),
            "--no-progress",
            "--time-limit",
            "300",
        ]
    )
    assert code == 0, capsys.readouterr().err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(planning.OUTPUTS + (".dangerfield-outputs",))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner"] == "RRTstar" and summary["seed"] == 2
    assert summary["length_baseline"] > 0 and summary["peak_danger"] > 0
    with open(out / "path.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == planning.path_columns(6)
    table = np.array(rows[1:], dtype=float)
    assert table[0, 0] == 0.0 and np.all(np.diff(table[:, 0]) > 0)
    np.testing.assert_array_equal(table[0, 1:7], planning.scene("puma560").q_start)
    assert float(rows[-1][-4]) > 0  # danger at the goal
    for png in ("danger.png", "snapshots.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_cli_plan_errors(tmp_path, capsys):
    code = cli.main(["plan", "--iterations", "1", "--out", str(tmp_path / "x"), "--no-progress"])
    assert code == 1
    assert "no solution" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    code = cli.main(["plan", "--seed", "0", "--out", str(tmp_path / "y"), "--no-progress"])
    assert code == 2
    assert "seed must be an integer >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["plan", "--planner", "RRT"])
