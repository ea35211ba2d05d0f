"""pytest-benchmark: one controller step against the bare Pinocchio pass, and simulations.

    pytest benches/test_bench_control.py --benchmark-enable

Groups:

* ``controller step panda`` — the bare pass any torque controller makes
  anyway (``forwardKinematics``, ``crba``, ``nonLinearEffects``,
  ``computeJointJacobians``, one frame Jacobian) against one
  ``DangerFieldController.torque`` call for the Panda: with 3 spherical
  obstacles at rest on a fixed target, and with a three-capsule human arm
  moving, a trajectory and speed scaling. The ratio of the means is the
  controller's cost in bare passes.
* ``simulation`` — the 5 s, 1 kHz Panda "circle" scenario with danger field
  control and its baseline (two runs: controller, forward dynamics and
  semi-implicit Euler; no plots), and the whole 10 s "crossing" scenario for
  the Panda (its three controllers, no plots), each with the loop in Rust
  (its own M and b + g, the default) and with the loop a user would write in
  Python: Pinocchio's ``crba`` and ``nonLinearEffects`` and one
  ``torque()`` call per step (``dynamics="pinocchio"``); the Rust loop's
  runs go on threads of their own (the default), and for "crossing" also one
  after another (``workers=1``). Faster than real time by simulated time /
  time.

* ``one run`` — the 5 s danger-controlled "circle" run of the Panda alone:
  one ``rollout`` (the loop in Rust) against the loop a user writes in
  Python (``torque()``, ``pin.aba``, semi-implicit Euler).

Every benchmark records ``extra_info``: case, implementation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import human, robots, scenarios, simulation
from dangerfield.control import DangerFieldController
from dangerfield.obstacles import Obstacles
from dangerfield.trajectory import stroke

STEP = "controller step panda"
SIM = "simulation"
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def panda():
    return robots.load("panda")


@pytest.fixture(scope="module")
def scene(panda):
    """A state near home; 3 spheres 0.1–0.2 m beyond the elbow, wrist and hand
    capsules; and a human arm reaching towards the hand."""
    rng = np.random.default_rng(0)
    q = panda.q_home + 0.1 * rng.normal(size=panda.nq)
    dq = 0.3 * rng.normal(size=panda.nv)
    pts = panda.segment_points(q)
    centres = []
    for k in (2, 4, 6):  # 0.1–0.2 m clear of the robot's capsules
        while True:
            d = rng.normal(size=3)
            c = pts[k] + (
                panda.link_radii.max() + 0.05 + rng.uniform(0.1, 0.2)
            ) * d / np.linalg.norm(d)
            if panda.distances(q, Obstacles.spheres(c, 0.05)).min() > 0.1:
                centres.append(c)
                break
    spheres = Obstacles.spheres(centres, 0.05)
    x = pts[-1]
    arm = human.arm(
        x + [0.7, 0.0, 0.35],
        x + [0.55, 0.0, 0.2],
        x + [0.42, 0.0, 0.1],
        x + [0.36, 0.0, 0.07],
        velocities=[[0, 0, 0], [-0.2, 0, 0], [-0.4, 0, 0], [-0.5, 0, 0]],
    )
    assert panda.distances(q, spheres).min() > 0 and panda.distances(q, arm).min() > 0
    return q, dq, spheres, arm


@pytest.mark.benchmark(group=STEP)
def test_step_bare_pinocchio(benchmark, panda, scene):
    benchmark.extra_info.update(case=STEP, implementation="bare Pinocchio pass")
    q, dq, _, _ = scene
    ctrl = DangerFieldController(panda)  # its model has the tool point frame
    model, data, frame = ctrl.model, ctrl.model.createData(), ctrl.tool_frame

    def bare():
        pin.forwardKinematics(model, data, q, dq)
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, dq)
        pin.computeJointJacobians(model, data, q)
        return pin.getFrameJacobian(model, data, frame, _LWA)

    J = benchmark(bare)
    assert J.shape == (6, panda.nv)


@pytest.mark.benchmark(group=STEP)
def test_step_torque_three_spheres(benchmark, panda, scene):
    benchmark.extra_info.update(
        case=STEP, implementation="torque(), 3 spheres at rest, fixed target"
    )
    q, dq, spheres, _ = scene
    kw = dict(scenarios.PARAMETERS["panda"]["circle"]["controller"])
    ctrl = DangerFieldController(panda, dt=1e-3, **kw)
    tau = benchmark(ctrl.torque, q, dq, spheres)
    assert tau.shape == (panda.nv,) and np.all(np.isfinite(tau))
    assert ctrl.last_danger.shape == (3,)


@pytest.mark.benchmark(group=STEP)
def test_step_torque_arm_speed_scaling(benchmark, panda, scene):
    benchmark.extra_info.update(
        case=STEP, implementation="torque(), 3-capsule moving arm, trajectory, speed scaling"
    )
    q, dq, _, arm = scene
    x = panda.tool_point(q)
    kw = dict(scenarios.PARAMETERS["panda"]["crossing"]["controller"])
    traj = stroke(x, x + [0.0, -0.4, 0.0], period=2.4, cycles=1000)
    ctrl = DangerFieldController(panda, dt=1e-3, trajectory=traj, speed_scaling=True, **kw)
    tau = benchmark(ctrl.torque, q, dq, arm)
    assert np.all(np.isfinite(tau)) and ctrl.last_danger.shape == (3,)


@pytest.mark.benchmark(group=SIM)
@pytest.mark.parametrize("dynamics", simulation.DYNAMICS)
def test_simulation_circle_5s(benchmark, panda, dynamics):
    benchmark.extra_info.update(
        case=SIM, implementation=f"panda circle, 2 runs x 5 s, loop with {dynamics}"
    )
    res = benchmark.pedantic(
        simulation.simulate,
        args=("circle", panda),
        kwargs=dict(runs=("danger_control",), dynamics=dynamics),
        rounds=3,
        iterations=1,
        warmup_rounds=1,
    )

    assert res.run.q.shape == (5001, panda.nq) and res.run.m.min() < 0.5


@pytest.mark.benchmark(group=SIM)
@pytest.mark.parametrize(
    "dynamics, workers", [("rust", None), ("rust", 1), ("pinocchio", None)], ids=str
)
def test_simulation_crossing_10s(benchmark, panda, dynamics, workers):
    on = "one after another" if workers == 1 else "on threads"
    benchmark.extra_info.update(
        case=SIM,
        implementation=f"panda crossing, 3 controllers, 10 s, loop with {dynamics}, {on}",
    )
    res = benchmark.pedantic(
        simulation.simulate,
        args=("crossing", panda),
        kwargs=dict(dynamics=dynamics, workers=workers),
        rounds=3,
        iterations=1,
        warmup_rounds=1,
    )
    assert set(res.runs) == {"baseline", "paper", "speed_scaling"}


RUN = "one run"


@pytest.fixture(scope="module")
def circle_run(panda):
    """The danger-controlled run of the Panda's "circle": its controller's
    keywords and the sphere's rows at each of the 5001 samples."""
    p = scenarios.parameters(panda, "circle")
    t = np.arange(5001) * 1e-3
    kw = scenarios.run_controllers("circle", p)["danger_control"]
    return kw, scenarios.obstacle_rows(p["obstacle"], t)


@pytest.mark.benchmark(group=RUN)
def test_run_circle_rollout(benchmark, panda, circle_run):
    """The 5 s danger-controlled run alone, as ``simulate`` runs it: one
    ``rollout`` (the loop in Rust)."""
    benchmark.extra_info.update(case=RUN, implementation="panda circle 5 s, rollout (Rust loop)")
    kw, rows = circle_run
    ctrl = DangerFieldController(panda, dt=1e-3, **kw)

    def run():
        ctrl.reset()
        return ctrl.rollout(panda.q_home, np.zeros(panda.nv), rows)

    out = benchmark.pedantic(run, rounds=5, iterations=1, warmup_rounds=1)
    assert out.stopped is None and out.q.shape == (5001, panda.nq)


@pytest.mark.benchmark(group=RUN)
def test_run_circle_python_loop(benchmark, panda, circle_run):
    """The same run as a user writes it in Python: ``torque()`` (Pinocchio's
    crba and nonLinearEffects inside), Pinocchio's ABA, semi-implicit Euler."""
    benchmark.extra_info.update(
        case=RUN, implementation="panda circle 5 s, Python loop (torque, pin.aba)"
    )
    kw, rows = circle_run
    ctrl = DangerFieldController(panda, dt=1e-3, **kw)
    model, data = panda.model, panda.model.createData()
    steps = Obstacles.series(rows)

    def run():
        ctrl.reset()
        q, dq = panda.q_home.copy(), np.zeros(panda.nv)
        for obstacles in steps:
            tau = ctrl.torque(q, dq, obstacles)
            dq = dq + 1e-3 * pin.aba(model, data, q, dq, tau)
            q = q + 1e-3 * dq
        return q

    q = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert np.all(np.isfinite(q))
