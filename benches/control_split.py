"""Where one DangerFieldController.torque() step spends its time.

    python benches/control_split.py

For the Panda, with 3 spheres at rest on a fixed target and with a moving
three-capsule arm, a trajectory and speed scaling (the scenes of
benches/test_bench_control.py): the minimum over repeats of the Pinocchio
calls torque() makes, the trajectory sample, the one Rust call
(``_core.Controller.step``) and the whole step; the Python remainder is the
difference. Beside them, the bare Pinocchio pass of a torque controller.
"""

from __future__ import annotations

import os
import timeit

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from dangerfield import human, robots, scenarios  # noqa: E402
from dangerfield.control import DangerFieldController  # noqa: E402
from dangerfield.obstacles import Obstacles  # noqa: E402
from dangerfield.trajectory import stroke  # noqa: E402

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def best(f, number=2000, repeat=25):
    return min(timeit.repeat(f, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    panda = robots.load("panda")
    rng = np.random.default_rng(0)
    q = panda.q_home + 0.1 * rng.normal(size=panda.nq)
    dq = 0.3 * rng.normal(size=panda.nv)
    pts = panda.segment_points(q)
    centres = []
    for k in (2, 4, 6):
        while True:
            d = rng.normal(size=3)
            r = panda.link_radii.max() + 0.05 + rng.uniform(0.1, 0.2)
            c = pts[k] + r * d / np.linalg.norm(d)
            if panda.distances(q, Obstacles.spheres(c, 0.05)).min() > 0.1:
                centres.append(c)
                break
    spheres = Obstacles.spheres(centres, 0.05)
    x = panda.tool_point(q)
    arm = human.arm(
        x + [0.7, 0.0, 0.35], x + [0.55, 0.0, 0.2], x + [0.42, 0.0, 0.1], x + [0.36, 0.0, 0.07],
        velocities=[[0, 0, 0], [-0.2, 0, 0], [-0.4, 0, 0], [-0.5, 0, 0]],
    )  # fmt: skip
    cases = {
        "3 spheres, fixed target": (
            DangerFieldController(
                panda, dt=1e-3, **scenarios.PARAMETERS["panda"]["circle"]["controller"]
            ),
            spheres,
        ),
        "3-capsule arm, trajectory, speed scaling": (
            DangerFieldController(
                panda,
                dt=1e-3,
                trajectory=stroke(x, x + [0.0, -0.4, 0.0], period=2.4, cycles=1000),
                speed_scaling=True,
                **scenarios.PARAMETERS["panda"]["crossing"]["controller"],
            ),
            arm,
        ),
    }
    bare_model = cases["3 spheres, fixed target"][0].model
    bare_data = bare_model.createData()
    frame = cases["3 spheres, fixed target"][0].tool_frame

    def bare():
        pin.forwardKinematics(bare_model, bare_data, q, dq)
        pin.crba(bare_model, bare_data, q)
        pin.nonLinearEffects(bare_model, bare_data, q, dq)
        pin.computeJointJacobians(bare_model, bare_data, q)
        return pin.getFrameJacobian(bare_model, bare_data, frame, LWA)

    t_bare = best(bare)
    print(f"bare Pinocchio pass: {t_bare:.2f} µs")
    print()
    print("| case | torque() | Pinocchio | trajectory | Rust step | Python remainder | ratio |")
    print("|---|---|---|---|---|---|---|")
    for name, (ctrl, obs) in cases.items():
        t_total, t_pin, t_traj, t_step = split(ctrl, obs, q, dq)
        rest = t_total - t_pin - t_traj - t_step
        print(
            f"| {name} | {t_total:.1f} µs | {t_pin:.1f} µs | {t_traj:.1f} µs | {t_step:.1f} µs | "
            f"{rest:.1f} µs | {t_total / t_bare:.1f}× |"
        )


def split(ctrl, obs, q, dq):
    """(torque(), its Pinocchio calls, its trajectory sample, its Rust call), µs."""
    m, d = ctrl.model, ctrl.data
    ctrl.torque(q, dq, obs)

    def pinocchio():
        M = pin.crba(m, d, q)
        nle = pin.nonLinearEffects(m, d, q, dq)
        post = pin.difference(m, ctrl.q_rest, q) if ctrl.posture_gain else None
        return M, nle, post

    M, nle, post = pinocchio()
    traj = ctrl.trajectory
    path = None if traj is None else traj.sample(0.5)
    step = ctrl._core.step  # the one Rust call, alone
    rows = obs.rows
    t_total = best(lambda: ctrl.torque(q, dq, obs))
    t_pin = best(pinocchio)
    t_traj = 0.0 if traj is None else best(lambda: traj.sample(0.5))
    t_step = best(lambda: step(q, dq, M, nle, None, None, post, rows, None, path, 1e-3, None))
    return t_total, t_pin, t_traj, t_step


if __name__ == "__main__":
    main()
