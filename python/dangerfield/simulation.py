"""The simulations of Section VI: a robot holds its tool point while an obstacle passes.

Two scenarios, each run twice (with the danger field control and, as the
baseline, with the same task controller but without the danger subtask):

``"line"`` (Figs. 4–5)
    The task holds the tool point still while a spherical obstacle moves on a
    straight line whose distance to the robot slowly decreases. The danger at
    the obstacle stays below Δ = 20, the task is never suspended, and the robot
    moves in its null space to less dangerous postures: the peak danger is
    clearly below the baseline's.
``"circle"`` (Figs. 6–7)
    The obstacle moves on a circle that passes very close to the tool point.
    The danger exceeds Δ, the task is suspended (m = 0) and the arm yields:
    the tool point leaves its target while the danger stays near Δ. When the
    obstacle has passed the danger drops, the task resumes and the tool point
    returns.

The danger is always evaluated at the obstacle's point nearest the robot: the
sphere's centre moved by its radius towards the robot's closest point (the
controller's ``radii=`` option).

Integration
-----------
Forward dynamics by Pinocchio's ABA (``pin.aba``) with a fixed step ``dt``
(1 ms) and semi-implicit (symplectic) Euler: ``q̇ₖ₊₁ = q̇ₖ + dt q̈ₖ``,
``qₖ₊₁ = qₖ ⊕ dt q̇ₖ₊₁`` (``pin.integrate``). The torque is held over the step
(zero-order hold, as a 1 kHz digital controller would). The run lasts
``t_f = 5 s`` (Section VI). The state is checked every step: if it stops
being finite, :class:`SimulationDivergedError` names the step and the time.

Parameters
----------
:data:`PARAMETERS` holds, per robot and scenario, the field's k1, k2, γ, the
controller's gains and the obstacle's path; robots not in it (``"ur5"``, a
URDF) get :func:`default_parameters`, a geometry placed relative to the
robot's home tool point and reach.

API
---
:func:`simulate` runs a scenario and returns a :class:`SimulationResult`;
:func:`write_outputs` writes ``summary.json``, ``timeseries.csv`` and the
figures; :func:`register_cli` adds ``dangerfield simulate``; :func:`run_demo`
is ``dangerfield demo``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from . import robots as _robots
from .control import DangerFieldController

__all__ = [
    "PARAMETERS",
    "SCENARIOS",
    "SimulationDivergedError",
    "SimulationResult",
    "default_parameters",
    "obstacle_path",
    "parameters",
    "register_cli",
    "run_demo",
    "simulate",
    "write_outputs",
]

SCENARIOS = ("line", "circle")

#: Duration of Section VI, seconds.
T_FINAL = 5.0
#: Control and integration step, seconds.
DT = 1e-3

# ----------------------------------------------------------------------------
# the parameter table
#
# Per (robot, scenario):
#   controller : keyword arguments of DangerFieldController (thresholds = Δ,
#                k_F in N per field unit, k1, k2, gamma of eq. 11, kp in 1/s²,
#                kd in 1/s, damping ζ in 1/s, m_filter in s or None)
#   obstacle   : the sphere: radius (m) and its centre's path,
#                  "line":   start, end (m), travelled at constant speed over t_f;
#                  "circle": centre (m), radius rho (m), two orthonormal vectors
#                            u, v of its plane, phase0 (rad) and angular speed omega
#                            (rad/s): c(t) = centre + ρ (cos(φ0 + ω t) u + sin(φ0 + ω t) v)
#   q0         : initial configuration (None: the robot's q_home), at rest.
#
# Choices (the paper gives only Δ = 20 and t_f = 5 s):
# * Gains, all robots: kp = 100 1/s² and kd = 20 1/s (critically damped task,
#   ω = 10 rad/s: the tool point returns from a 10 cm excursion without
#   whipping the arm), null-space / suspended damping ζ = 10 1/s; m unfiltered
#   (eq. 17 as printed; in the circle scenario it chatters while the danger
#   slides along Δ, which is what keeps the danger "nearly constant").
# * k2 = 0.2, γ = 1: the arm moves slowly, so the field is mostly its static
#   part; γ = 1 makes motion straight away from a point add no danger.
# * k1 sets the danger level: Puma 1.5 (its chain sums to ≈ 12 at 0.4 m from
#   the forearm), Panda 1.0.
# * k_F: Puma 1.0 N per field unit; the Panda's wrist is ≈ 30 times lighter
#   (no motor armature in its URDF), so 0.2, which gives a null-space motion
#   of similar speed.
# * "line": the sphere (radius 5 cm) rises towards the forearm from below on
#   the −y side (Puma) or passes the elbow on the −y side (Panda), its distance
#   to the arm held at q_home shrinking from ≈ 0.35–0.5 m to ≈ 0.1 m. No joint
#   limits are modelled (nor are they in the paper); these paths keep every
#   joint inside the model's limits (a line over the Puma's elbow gives a
#   larger danger reduction but bends its wrist 25° past its limit).
# * "circle": a horizontal circle of radius 0.2 m beyond the tool point at its
#   height, travelled from a sixth of a turn past its far side (t = 0) back to
#   its far side (t = 5 s), nearest the tool point (a few mm) at t = 2 s.

_GAINS = dict(kp=100.0, kd=20.0, damping=10.0, m_filter=None)
_THIRD_TURN = math.pi / 3.0

PARAMETERS: Dict[str, Dict[str, Dict[str, Any]]] = {
    "puma560": {
        "line": {
            "controller": dict(thresholds=20.0, k_F=1.0, k1=1.5, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="line", radius=0.05, start=(0.20, -0.60, 0.60), end=(0.50, -0.35, 0.75)
            ),
            "q0": None,
        },
        "circle": {
            "controller": dict(thresholds=20.0, k_F=1.0, k1=1.5, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="circle",
                radius=0.05,
                centre=(1.05, -0.15, 0.657),
                rho=0.20,
                u=(1.0, 0.0, 0.0),
                v=(0.0, 1.0, 0.0),
                phase0=_THIRD_TURN,
                omega=_THIRD_TURN,
            ),
            "q0": None,
        },
    },
    "panda": {
        "line": {
            "controller": dict(thresholds=20.0, k_F=0.2, k1=1.0, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="line", radius=0.05, start=(-0.30, -0.55, 0.75), end=(0.10, -0.18, 0.70)
            ),
            "q0": None,
        },
        "circle": {
            "controller": dict(thresholds=20.0, k_F=0.2, k1=1.0, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="circle",
                radius=0.05,
                centre=(0.57, 0.0, 0.487),
                rho=0.20,
                u=(1.0, 0.0, 0.0),
                v=(0.0, 1.0, 0.0),
                phase0=_THIRD_TURN,
                omega=_THIRD_TURN,
            ),
            "q0": None,
        },
    },
}


def default_parameters(robot: "_robots.Robot", scenario: str) -> Dict[str, Any]:
    """A scenario for a robot without an entry in :data:`PARAMETERS`.

    The geometry is placed relative to the robot's home posture: with ``x0``
    the home tool point, ``R = |x0 − base|`` its reach, and the "elbow" the
    chain point farthest from the base–tool line,

    * ``"line"``: the sphere (radius 0.06 R) passes the elbow on the side
      normal to the arm's plane, parallel to the base–tool direction, its
      distance to the elbow decreasing from 0.55 R to 0.3 R;
    * ``"circle"``: a circle of radius 0.3 R beyond the tool point (its centre
      at ``x0 + 0.33 R d``, ``d`` the outward base–tool direction), in the
      plane of ``d`` and the arm's normal, a sixth of a turn from its far side at
      t = 0, passing the tool point at 0.03 R at t = 2 s and back at its far side
      at t = 5 s.

    Controller parameters are those of the Puma 560 entry, with the field
    scaled by the reach (``k1 → k1 · R / 0.8``) so that the danger levels are
    comparable.
    """
    scenario = _scenario(scenario)
    pts = robot.segment_points(robot.q_home)
    base, x0 = pts[0], pts[-1]
    axis = x0 - base
    reach = float(np.linalg.norm(axis))
    if not reach > 1e-6:
        raise ValueError(f"{robot.name}: the home tool point is at the base; no default scenario")
    d = axis / reach
    rel = pts - base
    off = rel - np.outer(rel @ d, d)
    k = int(np.argmax(np.linalg.norm(off, axis=1)))
    elbow = pts[k]
    normal = np.cross(d, off[k])
    if np.linalg.norm(normal) < 1e-6 * reach:
        normal = np.cross(d, [0.0, 0.0, 1.0])
        if np.linalg.norm(normal) < 1e-6:
            normal = np.array([0.0, 1.0, 0.0])
    normal = normal / np.linalg.norm(normal)
    ctrl = dict(PARAMETERS["puma560"][scenario]["controller"])
    ctrl["k1"] = ctrl["k1"] * reach / 0.8
    if scenario == "line":
        start = elbow - 0.4 * reach * d + 0.55 * reach * normal
        end = elbow + 0.4 * reach * d + 0.30 * reach * normal
        obstacle = dict(kind="line", radius=0.06 * reach, start=tuple(start), end=tuple(end))
    else:
        rho = 0.3 * reach
        centre = x0 + (rho + 0.03 * reach + 0.06 * reach) * d
        obstacle = dict(
            kind="circle",
            radius=0.06 * reach,
            centre=tuple(centre),
            rho=rho,
            u=tuple(d),
            v=tuple(normal),
            phase0=_THIRD_TURN,
            omega=_THIRD_TURN,
        )
    return {"controller": ctrl, "obstacle": obstacle, "q0": None}


def parameters(robot: "_robots.Robot", scenario: str) -> Dict[str, Any]:
    """The parameters of a scenario for a robot: its :data:`PARAMETERS` entry or the default."""
    scenario = _scenario(scenario)
    entry = PARAMETERS.get(robot.name, {}).get(scenario)
    if entry is None:
        return default_parameters(robot, scenario)
    return copy.deepcopy(entry)


def _scenario(scenario: str) -> str:
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; known scenarios: {', '.join(SCENARIOS)}")
    return scenario


def obstacle_path(obstacle: Dict[str, Any], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """The sphere centre at times ``t`` (s), (len(t), 3); see :data:`PARAMETERS`.

    A line is travelled from ``start`` to ``end`` in ``obstacle["travel_time"]``
    seconds (default t_f = 5 s; a longer run continues along the line).
    """
    t = np.asarray(t, dtype=float)
    kind = obstacle.get("kind")
    if kind == "line":
        a = np.asarray(obstacle["start"], dtype=float)
        b = np.asarray(obstacle["end"], dtype=float)
        s = (t / float(obstacle.get("travel_time", T_FINAL)))[:, None]
        return a[None, :] + s * (b - a)[None, :]
    if kind == "circle":
        c = np.asarray(obstacle["centre"], dtype=float)
        u = np.asarray(obstacle["u"], dtype=float)
        v = np.asarray(obstacle["v"], dtype=float)
        phi = float(obstacle["phase0"]) + float(obstacle["omega"]) * t
        rho = float(obstacle["rho"])
        return c + rho * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    raise ValueError(f"obstacle kind must be 'line' or 'circle', got {kind!r}")


# ----------------------------------------------------------------------------
# results


class SimulationDivergedError(ValueError):
    """The simulated state stopped being finite (or the controller failed) at a step."""

    def __init__(self, message: str, step: int, time: float) -> None:
        super().__init__(message)
        self.step = step
        self.time = time


@dataclass
class SimulationResult:
    """One scenario, run with danger field control and without (the baseline).

    Arrays have one row per time sample ``t = 0, dt, …, t_f`` (K + 1 rows).

    Attributes
    ----------
    scenario, robot : str
    parameters : dict
        The parameters used (see :data:`PARAMETERS`).
    t : (K+1,) times, s
    q, dq : (K+1, nq), (K+1, nv) joint positions and velocities
    tau : (K+1, nv) torques applied from each sample on (the last row is the
        torque the controller would apply at t_f)
    obstacle : (K+1, 3) the sphere's centre
    obstacle_point : (K+1, 3) its point nearest the robot, where the danger is taken
    danger : (K+1,) the danger at the obstacle point
    m : (K+1,) the switch of eq. (17) as applied
    ee : (K+1, 3) the tool point; ``x_desired`` (3,) its target
    danger_baseline, ee_baseline, q_baseline : the same without the danger subtask
    summary : dict
        See :func:`summarize`.
    robot_model : Robot
        The robot simulated (for the figures).
    """

    scenario: str
    robot: str
    parameters: Dict[str, Any]
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64]
    obstacle: NDArray[np.float64]
    obstacle_point: NDArray[np.float64]
    danger: NDArray[np.float64]
    m: NDArray[np.float64]
    ee: NDArray[np.float64]
    x_desired: NDArray[np.float64]
    danger_baseline: NDArray[np.float64]
    ee_baseline: NDArray[np.float64]
    q_baseline: NDArray[np.float64]
    summary: Dict[str, Any] = field(default_factory=dict)
    robot_model: Optional["_robots.Robot"] = field(default=None, repr=False, compare=False)

    @property
    def ee_error(self) -> NDArray[np.float64]:
        """|tool point − target| per sample, metres."""
        return np.linalg.norm(self.ee - self.x_desired[None, :], axis=1)

    @property
    def ee_error_baseline(self) -> NDArray[np.float64]:
        return np.linalg.norm(self.ee_baseline - self.x_desired[None, :], axis=1)


def summarize(result: SimulationResult) -> Dict[str, Any]:
    """The summary of a run (the keys of ``summary.json``).

    ``scenario``, ``robot``, ``threshold`` (Δ), ``k1``, ``k2``, ``gamma``,
    ``k_F``, ``max_danger`` and ``max_danger_baseline`` (field units),
    ``max_ee_error`` and ``final_ee_error`` (metres, |tool point − target|),
    ``suspended_fraction`` (share of the samples with m < 0.5), and
    ``min_m``, ``duration``, ``dt``.
    """
    ctrl = result.parameters["controller"]
    err = result.ee_error
    th = ctrl.get("thresholds", 20.0)
    return {
        "scenario": result.scenario,
        "robot": result.robot,
        "threshold": float(th) if np.ndim(th) == 0 else [float(x) for x in np.ravel(th)],
        "k1": float(ctrl.get("k1", 1.0)),
        "k2": float(ctrl.get("k2", 1.0)),
        "gamma": float(ctrl.get("gamma", 1.0)),
        "k_F": float(ctrl.get("k_F", 0.0)),
        "max_danger": float(np.max(result.danger)),
        "max_danger_baseline": float(np.max(result.danger_baseline)),
        "max_ee_error": float(np.max(err)),
        "final_ee_error": float(err[-1]),
        "suspended_fraction": float(np.mean(result.m < 0.5)),
        "min_m": float(np.min(result.m)),
        "duration": float(result.t[-1]),
        "dt": float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0,
    }


# ----------------------------------------------------------------------------
# the simulation


def _merge(base: Dict[str, Any], overrides: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in (overrides or {}).items():
        if key in ("controller", "obstacle") and isinstance(value, dict):
            out[key].update(value)
        elif key in ("q0",):
            out[key] = value
        elif key in out["controller"] or key in (
            "thresholds",
            "k_F",
            "k1",
            "k2",
            "gamma",
            "kp",
            "kd",
            "damping",
            "m_filter",
            "weighting",
        ):
            out["controller"][key] = value
        else:
            raise ValueError(
                f"unknown simulation parameter {key!r}; give controller keywords "
                "(k_F, k1, k2, gamma, kp, kd, damping, m_filter, thresholds), "
                "'controller', 'obstacle' or 'q0'"
            )
    return out


def _run(
    robot: "_robots.Robot",
    params: Dict[str, Any],
    t: NDArray[np.float64],
    centres: NDArray[np.float64],
    dt: float,
    *,
    danger_control: bool,
    bar=None,
    label: str = "",
) -> Dict[str, NDArray[np.float64]]:
    """One run: controller in the loop, ABA, semi-implicit Euler."""
    ctrl_kw = dict(params["controller"])
    if not danger_control:
        ctrl_kw["k_F"] = 0.0
        ctrl_kw["thresholds"] = math.inf  # never suspend: the plain task controller
        ctrl_kw["m_filter"] = None
    controller = DangerFieldController(robot, dt=dt, **ctrl_kw)
    model = robot.model
    data = model.createData()
    radius = np.array([float(params["obstacle"]["radius"])])

    K = len(t) - 1
    nq, nv = robot.nq, robot.nv
    q0 = params.get("q0")
    q = np.array(robot.q_home if q0 is None else _robots._vector(q0, "q0", nq), dtype=float)
    dq = np.zeros(nv)
    # Checked once here, so the loop can use the controller's unchecked fast path.
    centres3 = _robots._real_array(centres, "obstacle path").reshape(K + 1, 1, 3)
    controller._obstacles(centres3[0], radius)  # the radius, and one obstacle per threshold
    torque = controller._torque
    aba, integrate = pin.aba, pin.integrate
    # Per step, references to the fresh arrays each call returns (stacked at the end).
    qs, dqs, taus, pts, dangers, ms, ees = [], [], [], [], [], [], []
    step_every = 100
    with np.errstate(all="ignore"):  # divergence is detected below, not by warnings
        for k in range(K + 1):
            try:
                tau = torque(q, dq, centres3[k], radius, None, dt)
            except ValueError as exc:
                # A state that is no longer finite makes the controller fail.
                if not (math.isfinite(q.sum()) and math.isfinite(dq.sum())):
                    raise SimulationDivergedError(
                        f"{label}the simulation diverged: the state is not finite at step {k} "
                        f"(t = {t[k]:.3f} s); the gains are too high for dt = {dt:g} s or the "
                        "obstacle hit the robot",
                        k,
                        float(t[k]),
                    ) from None
                raise SimulationDivergedError(
                    f"{label}the controller failed at step {k} (t = {t[k]:.3f} s): {exc}",
                    k,
                    float(t[k]),
                ) from None
            qs.append(q)
            dqs.append(dq)
            taus.append(tau)
            pts.append(controller.last_points)
            dangers.append(controller.last_danger)
            ms.append(controller.last_m)
            ees.append(controller.last_x)
            if k == K:
                break
            dq = dq + dt * aba(model, data, q, dq, tau)
            q = integrate(model, q, dq * dt)
            if bar is not None and (k + 1) % step_every == 0:
                bar.update(step_every)
    if bar is not None:
        bar.update(K - (K // step_every) * step_every)
    q_log, dq_log, tau_log = np.array(qs), np.array(dqs), np.array(taus)
    pt_log = np.concatenate(pts)
    danger = np.concatenate(dangers)
    m_log = np.array(ms, dtype=float)
    ee = np.array(ees)
    if not np.all(np.isfinite(tau_log)):
        bad = int(np.argmax(~np.all(np.isfinite(tau_log), axis=1)))
        raise SimulationDivergedError(
            f"{label}the simulation diverged: the torque is not finite at step {bad} "
            f"(t = {t[bad]:.3f} s)",
            bad,
            float(t[bad]),
        )
    return dict(
        q=q_log,
        dq=dq_log,
        tau=tau_log,
        obstacle_point=pt_log,
        danger=danger,
        m=m_log,
        ee=ee,
        x_desired=np.array(controller.x_desired),
    )


def simulate(
    scenario: str,
    robot: Union[str, "os.PathLike[str]", "_robots.Robot"] = "puma560",
    *,
    duration: float = T_FINAL,
    dt: float = DT,
    progress: bool = False,
    params: Optional[Dict[str, Any]] = None,
) -> SimulationResult:
    """Run a scenario of Section VI, with danger field control and without.

    Parameters
    ----------
    scenario : {"line", "circle"}
    robot : str, path or Robot, default "puma560"
        A built-in robot name, a URDF path, or a :class:`dangerfield.robots.Robot`.
    duration : float, default 5
        t_f, seconds.
    dt : float, default 0.001
        Step, seconds.
    progress : bool, default False
        Show a tqdm progress bar (on stderr).
    params : dict, optional
        Overrides of the scenario's parameters (see :data:`PARAMETERS`):
        controller keywords (``k_F=…``, ``kp=…``), or ``controller={…}``,
        ``obstacle={…}``, ``q0=…``.

    Raises
    ------
    ValueError
        Unknown scenario or robot, bad parameters.
    SimulationDivergedError
        The state went non-finite; the message names the step and the time.
    """
    scenario = _scenario(scenario)
    if not isinstance(robot, _robots.Robot):
        robot = _robots.load(robot)
    duration = float(duration)
    dt = float(dt)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(dt) and 0 < dt <= duration):
        raise ValueError(f"dt must be in (0, duration], got {dt!r}")
    p = _merge(parameters(robot, scenario), params)
    K = int(round(duration / dt))
    t = np.arange(K + 1) * dt
    centres = obstacle_path(p["obstacle"], t)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * K, desc=f"{robot.name} {scenario}", unit="step", file=sys.stderr)
    try:
        run = _run(robot, p, t, centres, dt, danger_control=True, bar=bar)
        base = _run(robot, p, t, centres, dt, danger_control=False, bar=bar, label="baseline: ")
    finally:
        if bar is not None:
            bar.close()
    result = SimulationResult(
        scenario=scenario,
        robot=robot.name,
        parameters=p,
        t=t,
        q=run["q"],
        dq=run["dq"],
        tau=run["tau"],
        obstacle=centres,
        obstacle_point=run["obstacle_point"],
        danger=run["danger"],
        m=run["m"],
        ee=run["ee"],
        x_desired=run["x_desired"],
        danger_baseline=base["danger"],
        ee_baseline=base["ee"],
        q_baseline=base["q"],
        robot_model=robot,
    )
    result.summary = summarize(result)
    return result


# ----------------------------------------------------------------------------
# outputs

#: Columns of ``timeseries.csv`` after ``t, q1…qn, dq1…dqn``.
_CSV_TAIL = ("obs_x", "obs_y", "obs_z", "danger", "m", "ee_x", "ee_y", "ee_z")

#: The figures :func:`write_outputs` writes.
FIGURES = ("snapshots.png", "danger.png", "tool_point.png")


def csv_columns(nq: int, nv: int) -> List[str]:
    """The header of ``timeseries.csv``."""
    return (
        ["t"]
        + [f"q{i}" for i in range(1, nq + 1)]
        + [f"dq{i}" for i in range(1, nv + 1)]
        + list(_CSV_TAIL)
    )


def write_timeseries(result: SimulationResult, path: Union[str, "os.PathLike[str]"]) -> None:
    """``timeseries.csv``: one row per sample, every number as ``repr`` (round-trips exactly).

    ``obs_x, obs_y, obs_z`` are the sphere's centre; ``danger`` is taken at its
    point nearest the robot; ``ee_*`` is the tool point.
    """
    nq, nv = result.q.shape[1], result.dq.shape[1]
    table = np.column_stack(
        [result.t, result.q, result.dq, result.obstacle, result.danger, result.m, result.ee]
    )
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(csv_columns(nq, nv))
        for row in table.tolist():
            writer.writerow([repr(x) for x in row])


def write_outputs(
    result: SimulationResult, out_dir: Union[str, "os.PathLike[str]"]
) -> Dict[str, Path]:
    """Write ``summary.json``, ``timeseries.csv`` and the figures into ``out_dir``.

    The directory is created if needed. Returns the written paths by name
    (``"summary"``, ``"timeseries"``, and each of :data:`FIGURES` without
    its suffix).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not (np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.ee))):
        raise ValueError("the result holds non-finite states; nothing written")
    paths: Dict[str, Path] = {}
    paths["summary"] = out / "summary.json"
    with open(paths["summary"], "w") as fh:
        json.dump(result.summary, fh, indent=2, allow_nan=False, default=_json_default)
        fh.write("\n")
    paths["timeseries"] = out / "timeseries.csv"
    write_timeseries(result, paths["timeseries"])
    robot = result.robot_model
    if robot is None:
        robot = _robots.load(result.robot)
    for name, fig in (
        ("snapshots", plot_snapshots(result, robot)),
        ("danger", plot_danger(result)),
        ("tool_point", plot_tool_point(result)),
    ):
        paths[name] = out / f"{name}.png"
        fig.savefig(paths[name], dpi=fig.dpi)
    return paths


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# ---- figures (matplotlib's Agg canvas directly, never pyplot)


def _figure(figsize, dpi=120):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _title(result: SimulationResult) -> str:
    s = result.summary
    return (
        f"{result.robot}, {result.scenario}: Δ = {s['threshold']:g}, k1 = {s['k1']:g}, "
        f"k2 = {s['k2']:g}, γ = {s['gamma']:g}, k_F = {s['k_F']:g}"
    )


def plot_snapshots(result: SimulationResult, robot: "_robots.Robot", n_snapshots: int = 8):
    """Figs. 4 and 6: the chain at several times and the obstacle's path.

    The initial and final postures and obstacle positions are labelled q(0),
    q(t_f), r_h(0), r_h(t_f) as in the paper; the grey postures are evenly
    spaced in time, plus the time of the largest tool point error.
    """
    fig = _figure((7.0, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    K = len(result.t) - 1
    idx = np.linspace(0, K, n_snapshots).round().astype(int)
    err = result.ee_error
    if err.max() > 1e-3:  # show the excursion of a suspended task too
        idx = np.append(idx, int(np.argmax(err)))
    idx = np.unique(idx)
    chains = [robot.segment_points(result.q[k]) for k in idx]
    for pts in chains[1:-1]:
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color="0.6", lw=1.0, alpha=0.8)
    for pts, colour, label, dz in (
        (chains[0], "tab:blue", "q(0)", 0.05),
        (chains[-1], "tab:red", "q(t_f)", -0.09),
    ):
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=colour, lw=2.5, ms=3.5, label=label)
        ax.text(
            *(_elbow(pts) + [0.0, 0.0, dz]), label, color=colour, fontsize=10, fontweight="bold"
        )
    base = chains[0][0]
    ax.plot([base[0]], [base[1]], [base[2]], "ks", ms=7)
    obs = result.obstacle
    ax.plot(obs[:, 0], obs[:, 1], obs[:, 2], "--", color="tab:green", lw=1.5, label="obstacle path")
    radius = float(result.parameters["obstacle"]["radius"])
    near = float(np.linalg.norm(obs[K] - obs[0])) < 4 * radius + 0.1
    for k, label, dz in (
        (0, "r_h(0)", radius + 0.03),
        (K, "r_h(t_f)", -(radius + 0.08) if near else radius + 0.03),
    ):
        _sphere(ax, obs[k], radius, "tab:green")
        ax.text(
            *(obs[k] + [0.0, 0.0, dz]), label, color="darkgreen", fontsize=10, fontweight="bold"
        )
    xd = result.x_desired
    ax.plot([xd[0]], [xd[1]], [xd[2]], "k*", ms=10, label="tool point target")
    allpts = np.vstack(chains + [obs])
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.1) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(centre[2] - half, lo[2] - 0.05), max(centre[2] - half, lo[2] - 0.05) + 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=22, azim=-60)
    ax.legend(loc="upper left", fontsize=8)
    what = (
        "null-space motion with obstacle avoidance"
        if result.scenario == "line"
        else "exceeding the threshold suspends the task"
    )
    ax.set_title(
        f"{result.robot}: {what}\n(grey: postures at t = "
        + ", ".join(f"{result.t[k]:.2g}" for k in idx[1:-1])
        + " s)",
        fontsize=10,
    )
    return fig


def _elbow(pts):
    """The chain point farthest from the base–tool line (where a label reads best)."""
    d = pts[-1] - pts[0]
    n = float(np.linalg.norm(d))
    rel = pts - pts[0]
    if n > 0:
        rel = rel - np.outer(rel @ (d / n), d / n)
    return pts[int(np.argmax(np.linalg.norm(rel, axis=1)))]


def _sphere(ax, c, r, colour):
    u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 9j]
    ax.plot_wireframe(
        c[0] + r * np.cos(u) * np.sin(v),
        c[1] + r * np.sin(u) * np.sin(v),
        c[2] + r * np.cos(v),
        color=colour,
        lw=0.5,
        alpha=0.7,
    )


def _shade_suspended(ax, t, m):
    sus = m < 0.5
    if not np.any(sus):
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], sus.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:orange", alpha=0.15, lw=0)


def plot_danger(result: SimulationResult):
    """Figs. 5 and 7 (top): the danger at the obstacle vs time, with and without control."""
    fig = _figure((7.5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    t = result.t
    th = result.summary["threshold"]
    base = result.danger_baseline
    ax.plot(t, result.danger, "-", color="tab:blue", lw=2, label="with danger field control")
    ax.plot(t, base, "--", color="0.4", lw=1.5, label="without (task controller only)")
    ax.axhline(th, color="tab:red", lw=1.2, ls=":", label=f"threshold Δ = {th:g}")
    _shade_suspended(ax, t, result.m)
    top = max(float(np.max(result.danger)), float(th)) * 1.35
    if float(np.max(base)) > 2.0 * top:
        ax.set_ylim(0, top)
        k = int(np.argmax(base))
        dx = -0.22 if t[k] > 0.5 * t[-1] else 0.05
        ax.annotate(
            f"baseline peak {base[k]:.3g}",
            xy=(t[k], top),
            xytext=(t[k] + dx * t[-1], top * 0.88),
            fontsize=8,
            color="0.3",
            arrowprops=dict(arrowstyle="->", color="0.4"),
        )
    else:
        ax.set_ylim(0, max(top, float(np.max(base)) * 1.1))
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("CDF at the obstacle")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    sfx = " (shaded: task suspended, m = 0)" if np.any(result.m < 0.5) else ""
    ax.set_title(_title(result) + sfx, fontsize=9)
    fig.tight_layout()
    return fig


def plot_tool_point(result: SimulationResult):
    """Fig. 7 (bottom): the tool point's coordinates vs time, and m."""
    fig = _figure((7.5, 6.0))
    t = result.t
    axes = fig.subplots(4, 1, sharex=True, gridspec_kw=dict(height_ratios=[1, 1, 1, 0.6]))
    for i, (ax, name) in enumerate(zip(axes[:3], "xyz")):
        ax.plot(
            t, result.ee[:, i], "-", color="tab:blue", lw=1.8, label="with danger field control"
        )
        ax.plot(t, result.ee_baseline[:, i], "--", color="0.5", lw=1.0, label="without")
        ax.axhline(result.x_desired[i], color="k", lw=0.8, ls=":", label="target")
        span = float(np.ptp(np.concatenate([result.ee[:, i], result.ee_baseline[:, i]])))
        half = max(span * 0.6, 0.005)
        mid = 0.5 * (
            float(np.max(np.concatenate([result.ee[:, i], [result.x_desired[i]]])))
            + float(np.min(np.concatenate([result.ee[:, i], [result.x_desired[i]]])))
        )
        ax.set_ylim(mid - half, mid + half)
        ax.set_ylabel(f"{name}_ee [m]")
        ax.grid(alpha=0.3)
        _shade_suspended(ax, t, result.m)
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=3, frameon=False)
    axes[3].plot(t, result.m, "-", color="tab:orange", lw=1.0, drawstyle="steps-post", label="m")
    if np.any((result.m > 0.0) & (result.m < 1.0)) or np.any(np.diff(result.m) != 0):
        w = max(1, int(round(0.02 / max(float(t[1] - t[0]), 1e-12)))) if len(t) > 1 else 1
        kernel = np.ones(w)
        avg = np.convolve(result.m, kernel, mode="same") / np.convolve(
            np.ones_like(result.m), kernel, mode="same"
        )
        axes[3].plot(t, avg, "-", color="k", lw=1.0, label=f"m, {w}-step average")
        axes[3].legend(loc="lower left", fontsize=7, ncol=2)
    axes[3].set_ylim(-0.1, 1.1)
    axes[3].set_ylabel("m")
    axes[3].set_xlabel("t [s]")
    axes[3].grid(alpha=0.3)
    s = result.summary
    fig.suptitle(
        f"{result.robot}, {result.scenario}: tool point "
        f"(max error {s['max_ee_error'] * 1e3:.3g} mm, final {s['final_ee_error'] * 1e3:.3g} mm)",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------
# command line


def _print_summary(summary: Dict[str, Any]) -> None:
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
            if key.endswith("ee_error"):
                text += f" m ({value * 1e3:.3g} mm)"
        else:
            text = str(value)
        print(f"  {key:<{width}}  {text}")


def _cli_simulate(args: argparse.Namespace) -> int:
    result = simulate(
        args.scenario, args.robot, duration=args.duration, dt=args.dt, progress=not args.no_progress
    )
    out = args.out or f"dangerfield-{result.robot}-{result.scenario}"
    paths = write_outputs(result, out)
    print(f"wrote {', '.join(p.name for p in paths.values())} to {Path(out).resolve()}")
    _print_summary(result.summary)
    return 0


def register_cli(subparsers) -> None:
    """Register ``dangerfield simulate {line,circle}`` on the CLI's subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="the simulations of Section VI (Figs. 4–7)",
        description="Run a scenario of Section VI with danger field control and without, and "
        "write summary.json, timeseries.csv and PNG figures.",
    )
    p.add_argument("scenario", choices=SCENARIOS, help="line: Figs. 4–5; circle: Figs. 6–7")
    p.add_argument(
        "--robot",
        default="puma560",
        help="puma560, panda, ur5 or the path of a URDF file (default %(default)s)",
    )
    p.add_argument(
        "--out", default=None, help="output directory (default ./dangerfield-ROBOT-SCENARIO)"
    )
    p.add_argument("--duration", type=float, default=T_FINAL, help="t_f in s (default %(default)s)")
    p.add_argument("--dt", type=float, default=DT, help="step in s (default %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_simulate)


def run_demo(args: Optional[argparse.Namespace] = None) -> int:
    """``dangerfield demo``: the "line" scenario for the Puma 560, written to ./dangerfield-demo."""
    progress = not getattr(args, "no_progress", False)
    result = simulate("line", "puma560", progress=progress)
    out = Path("dangerfield-demo")
    paths = write_outputs(result, out)
    print(
        "Danger field control, Section VI 'line' scenario on the Puma 560: the tool point is held "
        "while a sphere approaches; the arm moves in its null space."
    )
    print(f"wrote {', '.join(p.name for p in paths.values())} to {out.resolve()}")
    _print_summary(result.summary)
    return 0
