"""The scenarios: parameters, obstacle motions and tasks.

Three scenarios, each a set of runs of the same robot with different
controllers (:func:`dangerfield.simulation.simulate` runs them):

``"line"`` (Section VI, Figs. 4–5)
    The task holds the tool point while a sphere moves on a straight line
    whose distance to the robot slowly decreases. Runs: ``danger_control``
    (eqs. 17–19) and ``baseline`` (the task controller only).
``"circle"`` (Figs. 6–7)
    The sphere moves on a circle that passes very close to the tool point:
    the danger reaches Δ, the task is suspended, the arm yields and returns.
    Runs as for ``"line"``.
``"crossing"`` (beyond the paper)
    The tool point runs a repeated straight pick-and-place stroke (0.4 m,
    minimum-jerk legs, peak tool speed 0.63 m/s, a rest at each end) while a
    human arm of three capsules reaches into the workspace across the
    stroke, stays and withdraws. Runs: ``baseline`` (task only),
    ``paper`` (eqs. 17–19 with the ramp switch) and ``speed_scaling`` (the
    same with the trajectory's speed scaled by the kinetic split).

Obstacles move, and the field sees their velocity (the robot's motion
relative to them): the spheres of ``line`` and ``circle`` with the velocity
of their path, the arm with the velocities of its four points.

:data:`PARAMETERS` holds, per robot and scenario, the field's k1, k2, γ, the
controller's gains, the obstacle's motion and the task; robots not in it
(``"ur5"``, a URDF) get :func:`default_parameters` for ``line`` and
``circle``, placed relative to the robot's home posture.

Choices (the paper gives only Δ = 20 and t_f = 5 s):

* Gains, all robots: kp = 100 1/s², kd = 20 1/s (critically damped task,
  ω = 10 rad/s), null-space / suspended damping ζ = 10 1/s; the switch is the
  controller's default ramp (m falls from 1 at 0.8 Δ to 0 at Δ), which keeps m
  from chattering where the paper's step flips at every step while the danger
  slides along Δ.
* ``line``/``circle``: k2 = 0.2, γ = 1 (the arm moves slowly; the field is
  mostly its static part); k1: Puma 1.5, Panda 1.0; k_F: Puma 1.0 N per field
  unit, Panda 0.2 (its wrist is ≈ 30 times lighter: no motor armature in
  its URDF), 0.15 in "circle" (where 0.2 pushes its fourth joint past its
  limit; joint limits are not modelled, nor are they in the paper).
  "line": the sphere (radius 5 cm) rises towards the forearm from below on
  the −y side (Puma) or passes the elbow (Panda), from ≈ 0.35–0.5 m
  to ≈ 0.1 m of the arm. "circle": a horizontal circle of radius 0.2 m beyond
  the tool point at its height, nearest the tool point (a few mm) at t = 2 s.
* ``crossing``: k1 = k2 = 1, γ = 1, so that without danger control the
  kinetic part is at least 30 % of the peak danger (``kinetic_share_at_peak``
  in the summary; about 60 %). The stroke starts at the home tool point
  (Puma along +y, Panda along −y), two cycles of 2.4 s with 0.3 s rests
  (6 s of path). The person stands 0.6 m (Puma) or 0.65 m (Panda) from the
  stroke's middle, shoulder 0.35 m above it; the arm reaches in over
  0.5–2 s with the hand stopping 0.2 m (Puma) or 0.32 m (Panda, whose link
  capsules are 0.10–0.16 m thick) from the stroke, stays, and withdraws over
  5.5–7 s. A posture stiffness (``posture_gain`` 10 and 16 1/s²) keeps the
  repeated stroke from drifting in the null space into the joint limits.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Dict, Optional

import numpy as np
from numpy.typing import NDArray

from . import human as _human
from . import robots as _robots
from .trajectory import Trajectory, stroke

__all__ = [
    "PARAMETERS",
    "RUNS",
    "SCENARIOS",
    "DT",
    "DURATION",
    "default_parameters",
    "obstacle_rows",
    "parameters",
    "run_controllers",
    "task_trajectory",
]

SCENARIOS = ("line", "circle", "crossing")

#: Default duration of each scenario, seconds (Section VI: t_f = 5 s).
DURATION = {"line": 5.0, "circle": 5.0, "crossing": 10.0}
#: Control and integration step, seconds.
DT = 1e-3

#: The runs of each scenario, in order; the first controlled one is the primary.
RUNS = {
    "line": ("danger_control", "baseline"),
    "circle": ("danger_control", "baseline"),
    "crossing": ("speed_scaling", "paper", "baseline"),
}

_GAINS = dict(kp=100.0, kd=20.0, damping=10.0, m_filter=None)
_THIRD_TURN = math.pi / 3.0

PARAMETERS: Dict[str, Dict[str, Dict[str, Any]]] = {
    "puma560": {
        "line": {
            "controller": dict(thresholds=20.0, k_F=1.0, k1=1.5, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="line", radius=0.05, start=(0.20, -0.60, 0.60), end=(0.50, -0.35, 0.75)
            ),
            "task": dict(kind="hold"),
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
            "task": dict(kind="hold"),
            "q0": None,
        },
    },
    "panda": {
        "line": {
            "controller": dict(thresholds=20.0, k_F=0.2, k1=1.0, k2=0.2, gamma=1.0, **_GAINS),
            "obstacle": dict(
                kind="line", radius=0.05, start=(-0.30, -0.55, 0.75), end=(0.10, -0.18, 0.70)
            ),
            "task": dict(kind="hold"),
            "q0": None,
        },
        "circle": {
            "controller": dict(thresholds=20.0, k_F=0.15, k1=1.0, k2=0.2, gamma=1.0, **_GAINS),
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
            "task": dict(kind="hold"),
            "q0": None,
        },
    },
}


def _crossing(
    x0,
    stroke_dir,
    toward,
    lateral_gain,
    controller,
    *,
    hand_gap,
    shoulder_dist,
    period=2.4,
    hold=0.3,
    cycles=2,
    times=(0.5, 2.0, 5.5, 7.0),
):
    """A ``crossing`` entry around the home tool point ``x0``: a stroke of 0.4 m
    along ``stroke_dir`` from x0, and an arm whose shoulder stands
    ``shoulder_dist`` from the stroke's middle along ``toward`` (from the robot
    to the person) and which reaches to ``hand_gap`` from it."""
    x0 = np.asarray(x0, dtype=float)
    d = np.asarray(stroke_dir, dtype=float)
    d = d / np.linalg.norm(d)
    w = np.asarray(toward, dtype=float)
    w = w / np.linalg.norm(w)
    mid = x0 + 0.2 * d
    up = np.array([0.0, 0.0, 1.0])
    shoulder = mid + shoulder_dist * w + 0.35 * up
    # Out: the arm hangs beside the body; in: it points at the stroke's middle.
    out = np.array(
        [
            shoulder,
            shoulder - 0.28 * up + 0.03 * w,
            shoulder - 0.53 * up + 0.06 * w,
            shoulder - 0.62 * up + 0.07 * w,
        ]
    )
    hand = mid + hand_gap * w + lateral_gain * d
    reach = hand - shoulder
    length = np.linalg.norm(reach)
    u = reach / length
    bend = np.cross(np.cross(u, up), u)
    bend = bend / np.linalg.norm(bend) if np.linalg.norm(bend) > 0 else up
    sag = max(0.0, (0.62**2 - length**2)) ** 0.5 * 0.5
    inn = np.array(
        [
            shoulder,
            shoulder + 0.28 / 0.62 * reach + sag * bend,
            shoulder + 0.53 / 0.62 * reach + 0.5 * sag * bend,
            hand,
        ]
    )
    return {
        "controller": dict(controller),
        "obstacle": dict(
            kind="human_arm", out=out.tolist(), **{"in": inn.tolist()}, times=tuple(times)
        ),
        "task": dict(
            kind="stroke",
            start=tuple(x0),
            end=tuple(x0 + 0.4 * d),
            period=period,
            cycles=cycles,
            hold=hold,
        ),
        "q0": None,
    }


def default_parameters(robot: "_robots.Robot", scenario: str) -> Dict[str, Any]:
    """A ``line`` or ``circle`` scenario for a robot without a :data:`PARAMETERS` entry.

    The geometry is placed relative to the robot's home posture: with ``x0``
    the home tool point, ``R = |x0 − base|`` its reach, and the "elbow" the
    chain point farthest from the base–tool line,

    * ``"line"``: the sphere (radius 0.06 R) passes the elbow on the side
      normal to the arm's plane, parallel to the base–tool direction, its
      distance to the elbow decreasing from 0.55 R to 0.3 R;
    * ``"circle"``: a circle of radius 0.3 R beyond the tool point (its centre
      at ``x0 + 0.39 R d``, ``d`` the outward base–tool direction), in the
      plane of ``d`` and the arm's normal, passing the tool point at 0.03 R.

    Controller parameters are those of the Puma 560 entry, with the field
    scaled by the reach (``k1 → k1 · R / 0.8``). ``crossing`` has no default:
    it needs a stroke and a person placed for the robot.
    """
    scenario = _scenario(scenario)
    if scenario == "crossing":
        raise ValueError(
            f"no 'crossing' scenario for robot {robot.name!r}: it is defined for "
            f"{', '.join(sorted(r for r in PARAMETERS if 'crossing' in PARAMETERS[r]))}"
        )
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
    return {"controller": ctrl, "obstacle": obstacle, "task": dict(kind="hold"), "q0": None}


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


def run_controllers(scenario: str, params: Dict[str, Any]) -> Dict[str, Dict[str, Any]]:
    """The controller keywords of each run of a scenario (see :data:`RUNS`)."""
    base = dict(params["controller"])
    out = {}
    for name in RUNS[_scenario(scenario)]:
        kw = dict(base)
        if name == "baseline":
            kw.update(k_F=0.0, thresholds=math.inf, m_filter=None)
        if name == "speed_scaling":
            kw["speed_scaling"] = True
        out[name] = kw
    return out


# ----------------------------------------------------------------------------
# obstacle motions


def _min_jerk(u):
    """σ(u) = 10u³ − 15u⁴ + 6u⁵ on [0, 1] and its derivative, clamped outside."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2


def obstacle_rows(obstacle: Dict[str, Any], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """The obstacles at the times ``t`` (s), as rows (len(t), N, 13) of
    :class:`dangerfield.obstacles.Obstacles` (positions and velocities)."""
    t = np.asarray(t, dtype=float)
    kind = obstacle.get("kind")
    if kind in ("line", "circle"):
        r = float(obstacle["radius"])
        if kind == "line":
            a = np.asarray(obstacle["start"], dtype=float)
            b = np.asarray(obstacle["end"], dtype=float)
            travel = float(obstacle.get("travel_time", DURATION["line"]))
            c = a[None, :] + (t / travel)[:, None] * (b - a)[None, :]
            v = np.broadcast_to((b - a) / travel, c.shape)
        else:
            centre = np.asarray(obstacle["centre"], dtype=float)
            u = np.asarray(obstacle["u"], dtype=float)
            w = np.asarray(obstacle["v"], dtype=float)
            om = float(obstacle["omega"])
            phi = float(obstacle["phase0"]) + om * t
            rho = float(obstacle["rho"])
            c = centre + rho * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
            v = rho * om * (-np.sin(phi)[:, None] * u + np.cos(phi)[:, None] * w)
        rows = np.concatenate([c, v, c, v, np.full((len(t), 1), r)], axis=1)
        return rows[:, None, :]
    if kind == "human_arm":
        out_pose = np.asarray(obstacle["out"], dtype=float)  # (4, 3)
        in_pose = np.asarray(obstacle["in"], dtype=float)
        t0, t1, t2, t3 = (float(x) for x in obstacle["times"])  # reach, in, leave, out
        reach, dreach = _min_jerk((t - t0) / (t1 - t0))
        leave, dleave = _min_jerk((t - t2) / (t3 - t2))
        sig = reach - leave
        dsig = dreach / (t1 - t0) - dleave / (t3 - t2)
        pts = out_pose[None] + sig[:, None, None] * (in_pose - out_pose)[None]  # (K, 4, 3)
        vel = dsig[:, None, None] * (in_pose - out_pose)[None]
        radii = _human.ARM_RADII
        r = np.array([radii["upper_arm"], radii["forearm"], radii["hand"]])
        rows = np.concatenate(
            [
                pts[:, :3],
                vel[:, :3],
                pts[:, 1:],
                vel[:, 1:],
                np.broadcast_to(r, (len(t), 3))[..., None],
            ],
            axis=2,
        )
        return rows
    raise ValueError(f"obstacle kind must be 'line', 'circle' or 'human_arm', got {kind!r}")


def task_trajectory(task: Dict[str, Any]) -> Optional[Trajectory]:
    """The task's trajectory (None: hold the tool point where it starts)."""
    kind = task.get("kind")
    if kind == "hold":
        return None
    if kind == "stroke":
        return stroke(
            task["start"], task["end"], task["period"], task["cycles"], hold=task.get("hold", 0.0)
        )
    raise ValueError(f"task kind must be 'hold' or 'stroke', got {kind!r}")


def merge(base: Dict[str, Any], overrides: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    """Scenario parameters with overrides: controller keywords at the top
    level or under ``"controller"``, and ``"obstacle"``, ``"task"``, ``"q0"``."""
    out = copy.deepcopy(base)
    known = (
        "thresholds",
        "k_F",
        "k1",
        "k2",
        "gamma",
        "kp",
        "kd",
        "damping",
        "posture_gain",
        "m_filter",
        "weighting",
        "switch",
        "ramp",
        "speed_threshold",
        "speed_rate",
        "speed_lag",
    )
    for key, value in (overrides or {}).items():
        if key in ("controller", "obstacle", "task") and isinstance(value, dict):
            out[key].update(value)
        elif key == "q0":
            out[key] = value
        elif key in out["controller"] or key in known:
            out["controller"][key] = value
        else:
            raise ValueError(
                f"unknown simulation parameter {key!r}; give controller keywords "
                f"({', '.join(known)}), 'controller', 'obstacle', 'task' or 'q0'"
            )
    return out


PARAMETERS["puma560"]["crossing"] = _crossing(
    (0.796, -0.15, 0.657),
    (0.0, 1.0, 0.0),
    (1.0, 0.0, 0.3),
    0.0,
    dict(thresholds=20.0, k_F=1.0, k1=1.0, k2=1.0, gamma=1.0, posture_gain=10.0, **_GAINS),
    hand_gap=0.2,
    shoulder_dist=0.6,
)
PARAMETERS["panda"]["crossing"] = _crossing(
    (0.307, 0.0, 0.487),
    (0.0, -1.0, 0.0),
    (1.0, 0.0, 0.3),
    0.0,
    dict(thresholds=20.0, k_F=0.2, k1=1.0, k2=1.0, gamma=1.0, posture_gain=16.0, **_GAINS),
    hand_gap=0.32,
    shoulder_dist=0.65,
)
