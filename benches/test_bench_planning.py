"""pytest-benchmark: danger-aware planning (dangerfield.planning).

    pytest benches/test_bench_planning.py --benchmark-enable

Groups:

* ``plan <robot>``: planning time of the "arm" scene at the acceptance
  quality of tests/test_planning.py (RRT*, its seed and iteration budget),
  the danger-aware path and the length-optimal baseline (one round each;
  the iteration budget, not the clock, ends them);
* ``motion cost <robot>``: one motion-cost evaluation of
  :class:`DangerObjective` (a motion across the arm, all its quadrature
  nodes in one state batch) beside the same motion evaluated with a Python
  loop of single-point calls (``Robot.segments`` and ``cumulative_field``
  per node and per obstacle point).
"""

from __future__ import annotations

import numpy as np
import pytest

import dangerfield as df
from dangerfield import planning, robots

ROBOTS = ("puma560", "panda")
#: As in tests/test_planning.py.
ITERATIONS = {"puma560": 1500, "panda": 3000}
SEED = 2


@pytest.fixture(scope="module", params=ROBOTS)
def setup(request):
    robot = robots.load(request.param)
    return robot, planning.scene(robot)


@pytest.mark.parametrize("objective", ["danger", "length"])
def test_plan(benchmark, setup, objective):
    robot, sc = setup
    benchmark.group = f"plan {robot.name}"
    benchmark.extra_info.update(
        case=f"plan {robot.name}",
        implementation=f"RRT* {objective}",
        iterations=ITERATIONS[robot.name],
    )
    res = benchmark.pedantic(
        planning.plan,
        args=(robot, sc.q_start, sc.q_goal, sc.obstacles),
        kwargs=dict(
            objective=objective, iterations=ITERATIONS[robot.name], time_limit=600.0, seed=SEED
        ),
        rounds=1,
        iterations=1,
    )
    benchmark.extra_info.update(
        planning_time=res.planning_time, length=res.length, peak_danger=res.peak_danger
    )


def _motion(robot, sc):
    q0, q1 = np.array(sc.q_start), np.array(sc.q_goal)
    return q0, q0 + 0.4 * (q1 - q0)


def test_motion_cost_batched(benchmark, setup):
    robot, sc = setup
    benchmark.group = f"motion cost {robot.name}"
    benchmark.extra_info.update(case=benchmark.group, implementation="DangerObjective.motion_cost")
    obj = planning.DangerObjective(robot, sc.obstacles)
    a, b = _motion(robot, sc)
    cost = benchmark(obj.motion_cost, a, b)
    assert cost == pytest.approx(single_point_loop(obj, robot, a, b), rel=1e-12)


def single_point_loop(obj, robot, a, b):
    """The same quadrature, each node's danger from single-point calls."""
    integral = obj._integral
    length = float(np.linalg.norm(b - a))
    panels = max(1, int(np.ceil(length / integral.resolution)))
    s = ((np.arange(panels)[:, None] + integral.x[None]) / panels).ravel()
    w = np.tile(integral.w, panels) / panels
    dq = (b - a) * (obj.speed / length)
    points = obj.danger.points
    params = obj.danger.params
    D = np.empty(len(s))
    for i, si in enumerate(s):
        r_a, v_a, r_b, v_b = robot.segments(a + si * (b - a), dq)
        D[i] = sum(df.cumulative_field(p, r_a, v_a, r_b, v_b, **params) for p in points)
    return length / obj.speed * float(w @ D)


def test_motion_cost_single_point_loop(benchmark, setup):
    robot, sc = setup
    benchmark.group = f"motion cost {robot.name}"
    benchmark.extra_info.update(case=benchmark.group, implementation="Python loop, single points")
    obj = planning.DangerObjective(robot, sc.obstacles)
    a, b = _motion(robot, sc)
    cost = benchmark(single_point_loop, obj, robot, a, b)
    assert cost == pytest.approx(obj.motion_cost(a, b), rel=1e-12)
