"""pytest-benchmark: one controller step against the bare Pinocchio pass, and a simulation.

    pytest benches/test_bench_control.py --benchmark-enable

Groups:

* ``controller step panda 3 obstacles`` — the bare pass any torque controller
  makes anyway (``forwardKinematics``, ``crba``, ``nonLinearEffects``,
  ``computeJointJacobians``, one frame Jacobian) against one
  ``DangerFieldController.torque`` call for the Panda with 3 spherical
  obstacles (public, checked API) and the unchecked fast path the simulation
  uses; the ratio of their means is the controller's cost in bare passes.
* ``simulation 5 s`` — one 5 s, 1 kHz run of the Panda "circle" scenario with
  danger field control (controller + ABA + semi-implicit Euler; no plots, no
  baseline run). Faster than real time by 5 s / mean.

Every benchmark records ``extra_info``: case, implementation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import robots, simulation
from dangerfield.control import DangerFieldController

STEP = "controller step panda 3 obstacles"
SIM = "simulation 5 s"
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def panda():
    return robots.load("panda")


@pytest.fixture(scope="module")
def scene(panda):
    """A state near home, and 3 spheres 0.1–0.2 m from the elbow, wrist and hand."""
    rng = np.random.default_rng(0)
    q = panda.q_home + 0.1 * rng.normal(size=panda.nq)
    dq = 0.3 * rng.normal(size=panda.nv)
    pts = panda.segment_points(q)
    obstacles = np.array(
        [pts[2] + [0.2, 0.1, 0.0], pts[4] + [0.0, -0.2, 0.05], pts[6] + [0.1, 0.1, 0.1]]
    )
    return q, dq, obstacles, np.full(3, 0.05)


def _controller(panda):
    kw = dict(simulation.PARAMETERS["panda"]["circle"]["controller"])
    return DangerFieldController(panda, dt=1e-3, **kw)


@pytest.mark.benchmark(group=STEP)
def test_step_bare_pinocchio(benchmark, panda, scene):
    benchmark.extra_info.update(case=STEP, implementation="bare Pinocchio pass")
    q, dq, _, _ = scene
    ctrl = _controller(panda)  # its model has the tool point frame
    model, data, frame = ctrl.model, ctrl.model.createData(), ctrl._tool_frame

    def bare():
        pin.forwardKinematics(model, data, q, dq)
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, dq)
        pin.computeJointJacobians(model, data, q)
        return pin.getFrameJacobian(model, data, frame, _LWA)

    J = benchmark(bare)
    assert J.shape == (6, panda.nv)


@pytest.mark.benchmark(group=STEP)
def test_step_torque(benchmark, panda, scene):
    benchmark.extra_info.update(case=STEP, implementation="DangerFieldController.torque")
    q, dq, obstacles, radii = scene
    ctrl = _controller(panda)
    tau = benchmark(ctrl.torque, q, dq, obstacles, radii=radii)
    assert tau.shape == (panda.nv,) and np.all(np.isfinite(tau))
    assert ctrl.last_danger.shape == (3,)


@pytest.mark.benchmark(group=STEP)
def test_step_torque_fast_path(benchmark, panda, scene):
    benchmark.extra_info.update(case=STEP, implementation="DangerFieldController._torque")
    q, dq, obstacles, radii = scene
    ctrl = _controller(panda)
    tau = benchmark(ctrl._torque, q, dq, obstacles, radii, None, 1e-3)
    assert np.array_equal(tau, ctrl.torque(q, dq, obstacles, radii=radii))


@pytest.mark.benchmark(group=SIM)
def test_simulation_5s(benchmark, panda):
    benchmark.extra_info.update(case=SIM, implementation="simulation._run (panda circle)")
    p = simulation.parameters(panda, "circle")
    t = np.arange(5001) * simulation.DT
    centres = simulation.obstacle_path(p["obstacle"], t)
    run = benchmark.pedantic(
        simulation._run,
        args=(panda, p, t, centres, simulation.DT),
        kwargs=dict(danger_control=True),
        rounds=3,
        iterations=1,
        warmup_rounds=1,
    )
    assert run["q"].shape == (5001, panda.nq) and np.min(run["m"]) == 0.0
