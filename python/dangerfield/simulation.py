"""Simulations: a robot under danger field control next to moving obstacles.

:func:`simulate` runs a scenario (:mod:`dangerfield.scenarios`) — each of its
runs, i.e. the same robot and obstacles under different controllers — and
returns a :class:`SimulationResult`; :mod:`dangerfield.report` writes its
files and figures.

Integration
-----------
Forward dynamics q̈ = M⁻¹(T − b − g), with a fixed step ``dt`` (1 ms) and
semi-implicit (symplectic) Euler: ``q̇ₖ₊₁ = q̇ₖ + dt q̈ₖ``,
``qₖ₊₁ = qₖ ⊕ dt q̇ₖ₊₁`` (``pin.integrate``; a plain sum where nq = nv).
q̈ is the controller step's own (M⁻¹ from its Cholesky factor of M), which is
what Pinocchio's ABA (``pin.aba``) returns at (q, q̇, T) to rounding
(``tests/test_simulation.py`` compares them). The torque is held over the
step (zero-order hold, as a 1 kHz digital controller would).

Two loops compute the same thing (``dynamics=``):

- ``"rust"``, the default where the model allows it (revolute and prismatic
  joints, :meth:`dangerfield.Robot.rigid_bodies`): the whole loop runs in the
  Rust core (:meth:`~dangerfield.DangerFieldController.rollout`), M and b + g
  from its own rigid-body dynamics, in pieces of 100 samples (the progress
  bar, Ctrl-C). A scenario's runs go on threads of their own (``workers``),
  each with its own controller: the same bits as one after another.
- ``"pinocchio"``: :meth:`~dangerfield.DangerFieldController.torque` each
  step with the obstacles of that step (Pinocchio's ``crba`` and
  ``nonLinearEffects`` inside) and the integration here.

They differ by the rounding of M and b + g (``tests/test_dynamics.py``). The
state is checked every step: if it stops being finite, or the controller
fails, :class:`SimulationDivergedError` names the step and the time.

What a run records
------------------
Per sample ``t = 0, dt, …, t_f``: q, q̇, the torque, the tool point and its
target, m, the speed scale s and the trajectory's clock, and per obstacle j
the worst point, the obstacle velocity subtracted, the static and kinetic
parts of the danger and the danger, and the distance between the obstacle and
the robot's link capsules. From q, q̇ and those columns every reported danger
can be recomputed (``tests/test_simulation.py`` does).
"""

from __future__ import annotations

import math
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Union

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from . import control as _control
from . import robots as _robots
from . import scenarios as _scenarios
from .control import DangerFieldController
from .obstacles import Obstacles

__all__ = ["Run", "SimulationDivergedError", "SimulationResult", "simulate", "summarize_run"]

_F = NDArray[np.float64]


class SimulationDivergedError(ValueError):
    """The simulated state stopped being finite (or the controller failed) at a step."""

    def __init__(self, message: str, step: int, time: float) -> None:
        super().__init__(message)
        self.step = step
        self.time = time


@dataclass
class Run:
    """One run: the robot under one controller. Arrays have one row per sample.

    ``q`` (K+1, nq), ``dq`` (K+1, nv), ``tau`` (K+1, nv) the torque applied
    from each sample on, ``ee`` (K+1, 3) the tool point, ``x_desired``
    (K+1, 3) its target, ``m``, ``s``, ``clock`` (K+1,) the switch, the speed
    scale and the trajectory's clock τ; per obstacle j (N of them):
    ``points`` (K+1, N, 3) the worst points, ``velocity`` (K+1, N, 3) the
    obstacle velocity subtracted, ``static``, ``kinetic``, ``danger``,
    ``distance`` (K+1, N). ``controller`` holds the keywords it was built with.
    """

    name: str
    controller: Dict[str, Any]
    q: _F
    dq: _F
    tau: _F
    ee: _F
    x_desired: _F
    m: _F
    s: _F
    clock: _F
    points: _F
    velocity: _F
    static: _F
    kinetic: _F
    danger: _F
    distance: _F
    summary: Dict[str, Any] = field(default_factory=dict)

    @property
    def ee_error(self) -> _F:
        """|tool point − target| per sample, metres."""
        return np.linalg.norm(self.ee - self.x_desired, axis=1)

    @property
    def max_danger(self) -> _F:
        """The largest danger over the obstacles, per sample (K+1,)."""
        if self.danger.shape[1] == 0:
            return np.zeros(self.danger.shape[0])
        return self.danger.max(axis=1)


@dataclass
class SimulationResult:
    """A scenario's runs. ``runs`` maps each run's name to its :class:`Run`
    (in :data:`dangerfield.scenarios.RUNS` order); ``primary`` names the main
    controlled run. ``obstacles`` (K+1, N, 13) are the obstacles' rows at every
    sample; ``trajectory_end`` the trajectory's last point (None for a hold
    task) and ``trajectory_duration`` its path duration."""

    scenario: str
    robot: str
    parameters: Dict[str, Any]
    t: _F
    obstacles: _F
    runs: Dict[str, Run]
    primary: str
    trajectory_end: Optional[_F] = None
    trajectory_duration: float = 0.0
    summary: Dict[str, Any] = field(default_factory=dict)
    robot_model: Optional["_robots.Robot"] = field(default=None, repr=False, compare=False)

    @property
    def run(self) -> Run:
        return self.runs[self.primary]

    @property
    def baseline(self) -> Run:
        return self.runs["baseline"]


def _transitions(m: _F) -> int:
    """How often m crosses 0.5 (a touch of 0.5 that turns back is no crossing)."""
    side = np.sign(m - 0.5)
    side = side[side != 0]
    return int(np.count_nonzero(np.diff(side)))


def summarize_run(run: Run, t: _F, trajectory_end, trajectory_duration: float) -> Dict[str, Any]:
    """A run's summary (see :func:`summarize`)."""
    D = run.max_danger
    k = int(np.argmax(D)) if len(D) else 0
    j = int(np.argmax(run.danger[k])) if run.danger.shape[1] else 0
    peak = float(D[k]) if len(D) else 0.0
    if run.danger.shape[1] and math.isfinite(peak) and peak > 0:
        at_peak = float(run.kinetic[k, j] / peak)
        share = run.kinetic / np.where(run.danger > 0, run.danger, np.inf)
        share = share[run.danger >= 0.5 * peak]
        share_max = float(share.max()) if share.size else 0.0
    else:
        at_peak = share_max = 0.0
    err = run.ee_error
    summary = {
        "max_danger": peak,
        "max_static": float(run.static.max()) if run.static.size else 0.0,
        "max_kinetic": float(run.kinetic.max()) if run.kinetic.size else 0.0,
        "kinetic_share_at_peak": at_peak,
        "kinetic_share_max": share_max,
        "max_ee_error": float(err.max()),
        "final_ee_error": float(err[-1]),
        "m_transitions": _transitions(run.m),
        "suspended_fraction": float(np.mean(run.m < 0.5)),
        "min_m": float(run.m.min()),
        "min_s": float(run.s.min()),
        "max_torque_step": float(np.max(np.abs(np.diff(run.tau, axis=0)))) if len(t) > 1 else 0.0,
        "min_distance": float(run.distance.min()) if run.distance.size else math.inf,
    }
    if trajectory_end is not None:
        done = np.flatnonzero(run.clock >= trajectory_duration - 1e-9)
        summary["task_delay"] = float(t[done[0]] - trajectory_duration) if done.size else math.inf
        summary["final_offset"] = float(np.linalg.norm(run.ee[-1] - trajectory_end))
    else:
        summary["task_delay"] = 0.0
    return summary


def summarize(result: SimulationResult) -> Dict[str, Any]:
    """The summary of a simulation (the keys of ``summary.json``).

    Top level, for the primary run: ``scenario``, ``robot``, ``threshold``
    (Δ), ``k1``, ``k2``, ``gamma``, ``k_F``, ``max_danger`` and
    ``max_danger_baseline`` (field units), ``max_ee_error`` and
    ``final_ee_error`` (metres, |tool point − target|),
    ``suspended_fraction`` (share of samples with m < 0.5), ``min_m``,
    ``kinetic_share_max`` (the largest K/(S + K) over the samples whose
    danger is at least half the peak) and ``kinetic_share_at_peak`` (K/(S + K)
    at the peak), ``m_transitions`` (how often m crosses 0.5),
    ``max_torque_step`` (the largest change of a joint torque between
    consecutive control periods, N·m), ``min_distance`` (the least distance
    between the obstacles and the robot's link capsules, m), ``task_delay``
    (how much later than its path time the trajectory finished, s; 0 for a
    hold task), ``duration``, ``dt``; and ``runs``: the same run keys for every
    run. With a trajectory, ``final_offset``: the distance from the final tool
    point to the trajectory's end, where an undisturbed run ends.
    """
    ctrl = result.parameters["controller"]
    th = ctrl.get("thresholds", 20.0)
    runs = {
        name: summarize_run(run, result.t, result.trajectory_end, result.trajectory_duration)
        for name, run in result.runs.items()
    }
    out = {
        "scenario": result.scenario,
        "robot": result.robot,
        "primary": result.primary,
        "threshold": float(th) if np.ndim(th) == 0 else [float(x) for x in np.ravel(th)],
        "k1": float(ctrl.get("k1", 1.0)),
        "k2": float(ctrl.get("k2", 1.0)),
        "gamma": float(ctrl.get("gamma", 1.0)),
        "k_F": float(ctrl.get("k_F", 0.0)),
    }
    out.update(runs[result.primary])
    out["max_danger_baseline"] = runs["baseline"]["max_danger"]
    out["kinetic_share_at_peak_baseline"] = runs["baseline"]["kinetic_share_at_peak"]
    out["duration"] = float(result.t[-1])
    out["dt"] = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0
    out["runs"] = runs
    return out


# ----------------------------------------------------------------------------
# the loop


def _cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def _integrator(model: pin.Model):
    """q ⊕ v: ``pin.integrate``, or q + v where every joint's configuration
    space is a vector space (nq = nv: Pinocchio then adds, to the same bits)."""
    if model.nq == model.nv:
        return np.add
    return lambda q, v: pin.integrate(model, q, v)


def _pinocchio_loop(controller, q0, t, steps, dt, advance, step_every, fail):
    """The loop with Pinocchio's dynamics: :meth:`~DangerFieldController.torque`
    each step (crba, nonLinearEffects), q̈ from the controller, integration
    here. Returns q, q̇, τ, state and table rows, one per sample."""
    K = len(t) - 1
    q, dq = q0.copy(), np.zeros(controller.nv)
    torque = controller.torque
    integrate = _integrator(controller.model)
    qs, dqs, taus, states, tables = [], [], [], [], []
    with np.errstate(all="ignore"):  # divergence is detected below, not by warnings
        for k in range(K + 1):
            try:
                # (a state the last integration step left non-finite is
                # caught here, by the controller's own check of q and dq)
                tau = torque(q, dq, steps[k])
            except ValueError as exc:
                fail(k, math.isfinite(q.sum()) and math.isfinite(dq.sum()), str(exc))
            # References to the fresh arrays each call returns, stacked at the end.
            qs.append(q)
            dqs.append(dq)
            taus.append(tau)
            states.append(controller.last_state)
            tables.append(controller.last_table)
            if k == K:
                break
            dq = dq + dt * controller.last_acceleration
            q = integrate(q, dq * dt)
            if (k + 1) % step_every == 0:
                advance(step_every)
    advance(K - (K // step_every) * step_every)
    N = len(steps[0])
    return (
        np.array(qs),
        np.array(dqs),
        np.array(taus),
        np.array(states),
        np.array(tables).reshape(K + 1, N, -1),
    )


def _rust_loop(controller, q0, rows, advance, step_every, fail, stop):
    """The loop in Rust (:meth:`~DangerFieldController.rollout`), in pieces of
    ``step_every`` samples for the progress bar and for ``stop``, an event
    that ends the run between two pieces (another run failed, or Ctrl-C)."""
    q, dq = q0.copy(), np.zeros(controller.nv)
    pieces = []
    for start in range(0, rows.shape[0], step_every):
        if stop.is_set():
            raise _Stopped
        part = controller.rollout(q, dq, rows[start : start + step_every])
        pieces.append(part)
        if part.stopped is not None:
            k, finite, message = part.stopped
            fail(start + k, finite, message)
        q, dq = part.q_next, part.dq_next
        advance(len(part.q) - (start == 0))
    return tuple(np.concatenate([getattr(p, f) for p in pieces]) for f in _ROLLOUT_FIELDS)


_ROLLOUT_FIELDS = ("q", "dq", "tau", "state", "table")


class _Stopped(Exception):
    """A run ended early because the simulation is being abandoned."""


#: ``dynamics=`` of :func:`simulate`.
DYNAMICS = ("rust", "pinocchio")


def _run(
    name: str,
    controller: DangerFieldController,
    controller_kw: Dict[str, Any],
    q0: _F,
    t: _F,
    rows: _F,
    dt: float,
    dynamics: str,
    advance,
    stop: threading.Event,
) -> Run:
    """One run: controller in the loop, q̈ = M⁻¹(T − b − g), semi-implicit Euler."""

    def fail(k: int, finite: bool, message: str):
        what = (
            f"the state is not finite (the gains are too high for dt = {dt:g} s?)"
            if not finite
            else f"the controller failed: {message}"
        )
        raise SimulationDivergedError(
            f"{name}: the simulation diverged at step {k} (t = {t[k]:.3f} s): {what}",
            k,
            float(t[k]),
        ) from None

    step_every = 100
    if dynamics == "rust":
        q, dq, tau, state, table = _rust_loop(controller, q0, rows, advance, step_every, fail, stop)
    else:
        steps = Obstacles.series(rows)
        q, dq, tau, state, table = _pinocchio_loop(
            controller, q0, t, steps, dt, advance, step_every, fail
        )
    S, T = _control.STATE, _control.TABLE
    # The clock at which each step sampled the trajectory: the one before it.
    clock = np.concatenate([[0.0], state[:-1, S["clock"]]])

    return Run(
        name=name,
        controller=dict(controller_kw),
        q=q,
        dq=dq,
        tau=tau,
        ee=state[:, S["x"]].copy(),
        x_desired=state[:, S["x_desired"]].copy(),
        m=state[:, S["m"]].copy(),
        s=state[:, S["s"]].copy(),
        clock=clock,
        points=table[:, :, T["points"]].copy(),
        velocity=table[:, :, T["velocity"]].copy(),
        static=table[:, :, T["static"]].copy(),
        kinetic=table[:, :, T["kinetic"]].copy(),
        danger=table[:, :, T["danger"]].copy(),
        distance=table[:, :, T["distance"]].copy(),
    )


def simulate(
    scenario: str,
    robot: Union[str, "os.PathLike[str]", "_robots.Robot"] = "puma560",
    *,
    duration: Optional[float] = None,
    dt: float = _scenarios.DT,
    progress: bool = False,
    params: Optional[Dict[str, Any]] = None,
    runs: Optional[tuple] = None,
    dynamics: Optional[str] = None,
    workers: Optional[int] = None,
) -> SimulationResult:
    """Run a scenario: each of its runs (controllers) on the same robot and obstacles.

    Parameters
    ----------
    scenario : {"line", "circle", "crossing"}
    robot : str, path or Robot, default "puma560"
        A built-in robot name, a URDF path, or a :class:`dangerfield.robots.Robot`.
    duration : float, optional
        t_f, seconds (default :data:`dangerfield.scenarios.DURATION`).
    dt : float, default 0.001
        Step, seconds.
    progress : bool, default False
        Show a tqdm progress bar (on stderr).
    params : dict, optional
        Overrides of the scenario's parameters (see
        :func:`dangerfield.scenarios.merge`).
    runs : tuple of str, optional
        A subset of the scenario's runs (default all; ``"baseline"`` is
        always included).
    dynamics : {"rust", "pinocchio"}, optional
        Where M and b + g come from: ``"rust"`` runs the whole loop in the
        Rust core (:meth:`~dangerfield.DangerFieldController.rollout`, its
        own rigid-body dynamics); ``"pinocchio"`` calls
        :meth:`~dangerfield.DangerFieldController.torque` each step, with
        Pinocchio's ``crba`` and ``nonLinearEffects``. The two agree to
        rounding. Default: ``"rust"`` where the model allows it
        (:meth:`dangerfield.Robot.rigid_bodies`: revolute and prismatic
        joints only), else ``"pinocchio"``.
    workers : int, optional
        With ``dynamics="rust"``, how many runs go at once on threads of
        their own (the Rust loop releases the GIL); default the CPUs this
        process may use. The results are the same bits whatever the number.
        A loop with Pinocchio always runs them one after another.

    Raises
    ------
    ValueError
        Unknown scenario, robot or run, bad parameters (an overflowing
        parameter set among them).
    SimulationDivergedError
        The state went non-finite or the controller failed; the message names
        the run, the step and the time.
    """
    scenario = _scenarios._scenario(scenario)
    if not isinstance(robot, _robots.Robot):
        robot = _robots.load(robot)
    duration = _scenarios.DURATION[scenario] if duration is None else float(duration)
    dt = float(dt)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(dt) and 0 < dt <= duration):
        raise ValueError(f"dt must be in (0, duration], got {dt!r}")
    p = _scenarios.merge(_scenarios.parameters(robot, scenario), params)
    controllers = _scenarios.run_controllers(scenario, p)
    names = tuple(controllers) if runs is None else tuple(runs)
    if dynamics is None:
        dynamics = "rust" if robot.rigid_bodies() is not None else "pinocchio"
    elif dynamics not in DYNAMICS:
        raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
    elif dynamics == "rust" and robot.rigid_bodies() is None:
        raise ValueError(
            f"dynamics='rust' needs a model of revolute and prismatic joints only; "
            f"{robot.name!r} has others"
        )
    unknown = [r for r in names if r not in controllers]
    if unknown:
        raise ValueError(f"unknown run(s) {unknown} for {scenario!r}; known: {tuple(controllers)}")
    if "baseline" not in names:
        names = names + ("baseline",)
    names = tuple(r for r in controllers if r in names)
    K = int(round(duration / dt))
    t = np.arange(K + 1) * dt
    rows = _scenarios.obstacle_rows(p["obstacle"], t)
    trajectory = _scenarios.task_trajectory(p["task"])
    q0 = p.get("q0")
    q0 = np.array(robot.q_home if q0 is None else _robots._vector(q0, "q0", robot.nq), dtype=float)
    # Build every controller first: a bad or overflowing parameter fails before any run.
    built = {
        name: DangerFieldController(robot, dt=dt, trajectory=trajectory, **kw)
        for name, kw in controllers.items()
    }
    if workers is None:
        workers = _cpus()
    elif not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if dynamics != "rust":
        workers = 1  # a loop with Pinocchio holds the GIL: threads would only wait

    bar, lock = None, threading.Lock()
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(names) * K, desc=f"{robot.name} {scenario}", unit="step", file=sys.stderr
        )

    def advance(n: int) -> None:
        if bar is not None:
            with lock:
                bar.update(n)

    stop = threading.Event()

    def run(name: str) -> Run:
        return _run(name, built[name], controllers[name], q0, t, rows, dt, dynamics, advance, stop)

    try:
        if workers == 1 or len(names) == 1:
            out = {name: run(name) for name in names}
        else:
            # Each run's controller and loop are its own, so the runs give the
            # same bits on threads as one after another; the first failure in
            # run order is the one raised.
            pool = ThreadPoolExecutor(max_workers=min(workers, len(names)))
            try:
                futures = {name: pool.submit(run, name) for name in names}
                out = {name: f.result() for name, f in futures.items()}
            except BaseException:
                stop.set()  # the other runs end at their next piece
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        if bar is not None:
            bar.close()
    primary = next((n for n in names if n != "baseline"), "baseline")
    result = SimulationResult(
        scenario=scenario,
        robot=robot.name,
        parameters=p,
        t=t,
        obstacles=rows,
        runs=out,
        primary=primary,
        trajectory_end=None if trajectory is None else trajectory(trajectory.duration)[0],
        trajectory_duration=0.0 if trajectory is None else trajectory.duration,
        robot_model=robot,
    )
    for run in out.values():
        run.summary = summarize_run(run, t, result.trajectory_end, result.trajectory_duration)
    result.summary = summarize(result)
    return result
