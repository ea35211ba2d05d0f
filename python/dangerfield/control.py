"""Danger-field based control of a redundant manipulator (Section V of the paper).

:class:`DangerFieldController` implements the control law of Lacevic & Rocco
(IROS 2010), eqs. (13)–(19), on a :class:`dangerfield.robots.Robot`, with
what a robot next to moving people needs beyond the paper:

* the task: the tool point follows ``x_desired`` (a fixed point) or a
  :class:`~dangerfield.trajectory.Trajectory` with velocity and acceleration
  feed-forward, by an operational-space PD controller on the task-space
  model (14)–(16);
* the subtask: virtual forces ``F = k_F · CDF⃗(r_j)`` (eqs. 10, 19) at every
  link's point closest to each obstacle's *worst point* r_j;
* obstacles that move and have volume (:class:`~dangerfield.obstacles.Obstacles`:
  points, spheres, capsules such as a human arm); the danger at an obstacle
  is the largest field over its surface, for the robot's motion relative to
  the obstacle;
* the switch ``m`` of eq. (17) without chatter (a continuous ramp, see
  below), and optionally speed scaling, which slows the trajectory's clock so
  that the predicted danger stays below a threshold.

The control law
---------------
With ``M``, ``b``, ``g`` of eq. (13) (Pinocchio's ``crba``, ``nonLinearEffects``
and ``computeGeneralizedGravity``), ``J`` the tool point's 3 × n translational
Jacobian (world-aligned), ``J̇q̇`` its classical acceleration at ``q̈ = 0``::

    A  = (J M⁻¹ Jᵀ)⁻¹                       (14)
    J̄  = M⁻¹ Jᵀ A,   N = I − J̄ J            dynamically consistent inverse, projector
    h  = J̄ᵀ b − A J̇q̇,   p = J̄ᵀ g            (15), (16)

    ẍ* = ẍ_d + Kp (x_d − x) + Kd (ẋ_d − ẋ)   the task's desired acceleration
    T_task    = Jᵀ (A ẍ* + h + p) + Nᵀ (b + g − D q̇)
    T_subtask = Σ_j Σ_k J(q, j, k)ᵀ k_F CDF⃗(r_j)                        (19)
    T = m T_task + [(1 − m) I + m Nᵀ] T_subtask + (1 − m)(b + g − D q̇)  (18)

``D = ζ M`` is a mass-weighted joint damping (``damping`` = ζ, in 1/s); with
``posture_gain`` = κ > 0, ``D q̇`` stands for ``M (ζ q̇ + κ (q ⊖ q_rest))`` throughout,
a weak pull towards a rest posture against the drift of a repeated task in the
null space. Two terms are added to the paper's (18), and both are needed by a
real arm:

* ``Nᵀ (b + g − D q̇)`` in ``T_task``: ``Jᵀ (h + p)`` compensates gravity and
  Coriolis forces only in the task directions; without the null-space part the
  posture would fall under gravity, and without damping null-space motion
  would never settle. Since ``Nᵀ M q̇ = M (N q̇)``, ``Nᵀ D q̇`` damps exactly the
  null-space velocity and leaves the task untouched.
* ``(1 − m)(b + g − D q̇)``: with the task suspended (``m = 0``) eq. (18) as
  printed leaves only ``T_subtask``, under which the arm would drop. With it the
  suspended arm floats (gravity compensated), yields to the virtual forces and
  is damped.

Altogether ``T = b + g + m Jᵀ A (ẍ* − J̇q̇) + [(1 − m) I + m Nᵀ](T_subtask − D q̇)``:
with ``m = 1`` the closed loop is exactly ``ẍ = ẍ*`` and the subtask acts only
in the null space; with ``m = 0`` it is ``M q̈ = T_subtask − D q̇``. The task
is the tool point's 3-D position, so the robot needs at least 3 joints.

The sign of the virtual force
-----------------------------
``CDF⃗(r_j)`` (eq. 10) points along ∇CDF, towards rising danger, which at an
obstacle near the robot is towards the robot. Applied *at the robot's* closest
point, a force along it points from the obstacle to the robot and pushes the
robot away from the obstacle. So ``F_k = +k_F · CDF⃗(r_j)`` with ``k_F > 0``,
as printed; ``tests/test_control.py`` checks that a pure subtask torque moves
the closest point away.

Obstacles and their danger
--------------------------
``obstacles`` are :class:`~dangerfield.obstacles.Obstacles` (or (N, 3)
points at rest, spheres with ``radii=``). For each obstacle j the Rust core
(``rust/src/chain.rs``) takes the velocity ``v_o`` of the obstacle's axis
point nearest the robot, subtracts it from every link end velocity (the
kinetic terms then see the robot's motion relative to the obstacle; a
constant shift keeps the closed form exact), and finds the worst point r_j:
the point of the obstacle's surface where that field is largest (projected
gradient ascent with the exact gradient, warm-started from the last call's
worst point). The danger ``CDF(r_j) = S_j + K_j`` splits into its static part
S (the k1 term) and kinetic part K (the k2 terms). ``J(q, j, k)`` is the
Jacobian of the material point of link k closest to r_j.

Contact: the robot's links are capsules (:attr:`Robot.link_radii`); where an
obstacle's surface touches or enters one, the danger is ``+inf``, the task is
suspended (m = 0), that obstacle's danger vector is zero (the arm floats,
gravity compensated and damped, pushed only by the other obstacles) and
:attr:`~DangerFieldController.last_status` names the obstacle and the link.
The torque stays finite.

The switch (17) without chatter
-------------------------------
Eq. (17) as printed (``switch="step"``) sets m = 1 while every danger is at
most its threshold Δ_j and m = 0 otherwise; at 1 kHz, with the danger sliding
along Δ, it flips hundreds of times a second. The default ``switch="ramp"``
makes m continuous in the danger: with ``u_j = (Δ_j − CDF(r_j)) / (w Δ_j)``
(``w`` = ``ramp``, default 0.1), ``m = min_j smoothstep(u_j)``, smoothstep(u) =
3u² − 2u³ on [0, 1] (0 below, 1 above): m = 1 up to (1 − w) Δ, 0 from Δ on, C¹
in between. ``m_filter = τ`` adds the first-order low-pass of the paper,
``τ ṁ = m_ramp − m`` (discretised exactly).

Trajectories and speed scaling
------------------------------
With ``trajectory=`` the task follows x(τ) with feed-forward, its clock τ
running at the speed scale s times the switch m: with r = s m, τ̇ = r,
``x_d = x(τ)``, ``ẋ_d = r x'(τ)``, ``ẍ_d = r² x''(τ) + ṡ m x'(τ)``: a suspended
task waits on its path rather than being pulled along it into the danger.
Without speed scaling s = 1. With
``speed_scaling=True`` s follows, rate-limited (``speed_rate`` 1/s, and the
first-order lag ``speed_lag`` s), the scale s* that keeps the predicted danger
at every obstacle at most ``speed_threshold`` (default (1 − 2w) Δ, a ramp
width below where the ramp of m begins, so that slowing down comes first):
moving at s times its nominal velocity (J̄ x'(τ), the path at full rate),
the danger at r_j is at most ``S + K_o + s K₁`` (K₁ the
kinetic part of the nominal motion, K_o that of the obstacle's own motion;
I3 is linear in the velocity and I2 subadditive), so
``s* = min_j clamp((Δ_s − S − K_o) / K₁, 0, 1)`` over obstacles with K₁ > 0.
When even s = 0 leaves the danger above Δ (the static part, or the obstacle
coming at the robot), the switch and the subtask take over as in the paper.
``torque(..., speed_scale=s)`` imposes s instead.

The filter and the control period
---------------------------------
The period ``dt`` is given to the constructor (``dt=0.001``) or to each
:meth:`~DangerFieldController.torque` call (which takes precedence). It is
needed by a filter on m, by speed scaling and by a trajectory (whose clock
it advances).

Cost
----
One :meth:`~DangerFieldController.torque` call runs Pinocchio's ``crba`` and
``nonLinearEffects`` (and ``difference`` with a posture gain), evaluates the
trajectory, and makes one call of the Rust core (``_core.Controller.step``,
rust/src/control.rs), which does the rest: the chain points, the joint
Jacobian and the tool point's J̇q̇ from q and q̇ (its own kinematics along the
chain's joints, rust/src/kinematics.rs, checked against Pinocchio's
``forwardKinematics``, ``computeJointJacobians`` and
``getFrameClassicalAcceleration``), M factored once (Cholesky) instead of M⁻¹, the danger
subtask, the switch and its filter, speed scaling and the clock, and the law
(18) (``benches/test_bench_control.py``). The controller owns a copy of the
robot's model (with a frame added at the tool point), its own
``pinocchio.Data`` and its Rust state, so it does not disturb ``robot.data``;
use one controller per thread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Tuple, Union

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import robots as _robots
from .obstacles import Obstacles, as_obstacles
from .trajectory import Trajectory

__all__ = ["DangerFieldController", "Rollout", "STATE", "SWITCHES", "TABLE", "TaskModel"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Defaults (see :class:`DangerFieldController`).
DEFAULT_THRESHOLD = 20.0
DEFAULT_K_F = 1.0
DEFAULT_KP = 100.0
DEFAULT_DAMPING = 10.0
DEFAULT_RAMP = 0.1
DEFAULT_SPEED_RATE = 2.0
DEFAULT_SPEED_LAG = 0.05
#: The forms of the switch m of eq. (17).
SWITCHES = ("ramp", "step")
#: Columns of :attr:`DangerFieldController.last_state`: m, m before the
#: filter, the speed scale s and its target s*, the trajectory's clock τ
#: after the call, the tool point and its target.
STATE = {
    "m": 0, "m_raw": 1, "s": 2, "s_target": 3, "clock": 4,
    "x": slice(5, 8), "x_desired": slice(8, 11),
}  # fmt: skip
_CLOCK = STATE["clock"]
#: Columns of :attr:`DangerFieldController.last_table`, one row per obstacle:
#: the worst point, the obstacle velocity subtracted, the danger vector, the
#: static and kinetic parts, the danger, the distance to the link capsules,
#: the nearest link, K_o and K₁ of speed scaling, and the field evaluations the
#: worst point's search took.
TABLE = {
    "points": slice(0, 3), "velocity": slice(3, 6), "danger_vector": slice(6, 9),
    "static": 9, "kinetic": 10, "danger": 11, "distance": 12, "nearest": 13,
    "kinetic_obstacle": 14, "kinetic_nominal": 15, "evaluations": 16,
}  # fmt: skip


class Rollout(NamedTuple):
    """Closed-loop samples (:meth:`DangerFieldController.rollout`): per
    sample ``q`` (S, nq), ``dq`` (S, nv), ``tau`` (S, nv), ``state`` (S, 11)
    and ``table`` (S, N, 17) (columns :data:`STATE` and :data:`TABLE`); the
    state after the last sample, ``q_next`` and ``dq_next``; and ``stopped``,
    None or (sample, whether the state was finite, the controller's message)."""

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64]
    state: NDArray[np.float64]
    table: NDArray[np.float64]
    q_next: NDArray[np.float64]
    dq_next: NDArray[np.float64]
    stopped: Optional[Tuple[int, bool, str]]


@dataclass(frozen=True)
class TaskModel:
    """The task-space model of eqs. (13)–(16) at one state.

    ``M`` (n, n), ``b`` (n,) Coriolis/centripetal torques, ``g`` (n,) gravity
    torques, ``J`` (3, n) tool point Jacobian, ``dJdq`` (3,) = J̇q̇, ``A`` (3, 3)
    operational-space inertia, ``Jbar`` (n, 3) dynamically consistent inverse,
    ``N`` (n, n) null-space projector ``I − J̄ J``, ``h`` and ``p`` (3,) of
    eqs. (15)–(16), ``x`` (3,) and ``dx`` (3,) the tool point and its velocity.
    """

    M: NDArray[np.float64]
    b: NDArray[np.float64]
    g: NDArray[np.float64]
    J: NDArray[np.float64]
    dJdq: NDArray[np.float64]
    A: NDArray[np.float64]
    Jbar: NDArray[np.float64]
    N: NDArray[np.float64]
    h: NDArray[np.float64]
    p: NDArray[np.float64]
    x: NDArray[np.float64]
    dx: NDArray[np.float64]


def _nonneg(value: object, name: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def _positive(value: object, name: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _gain(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """A scalar or (3,) task-space gain, returned as (3,)."""
    arr = _robots._real_array(np.atleast_1d(value), name)
    if arr.shape == (1,):
        arr = np.full(3, float(arr[0]))
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a scalar or have shape (3,), got {arr.shape}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {arr.tolist()}")
    return arr


def _check_shape(value: ArrayLike, name: str, n: int) -> NDArray[np.float64]:
    """(n,) float64 array; an ndarray of the right dtype and shape passes as is
    (the caller checks that it is finite)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        return value
    return _robots._vector(value, name, n)


def _thresholds(value: ArrayLike) -> Union[float, NDArray[np.float64]]:
    """Δ_j: a number > 0 (``inf`` allowed) or an (N,) array of them."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"thresholds must be a number or an (N,) array, got {value!r}") from None
    if arr.ndim > 1:
        raise ValueError(f"thresholds must be a scalar or have shape (N,), got {arr.shape}")
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise ValueError(f"thresholds must be > 0 (inf allowed), got {arr.tolist()}")
    return float(arr) if arr.ndim == 0 else arr


class DangerFieldController:
    """Kinetostatic danger field control, eqs. (14)–(19) (see the module docstring).

    Parameters
    ----------
    robot : Robot or str
        A :class:`dangerfield.robots.Robot` with at least 3 joints, or a
        name/URDF path for :func:`dangerfield.robots.load`. Its task is the
        tool point's position (3 task coordinates).
    thresholds : float or (N,) array_like, default 20
        Δ_j of eq. (17), in field units, > 0; ``inf`` never suspends the task.
        An array fixes the number of obstacles N.
    k_F : float, default 1
        Gain of the virtual force ``F = k_F · CDF⃗(r_j)`` (eq. 19), newtons per
        field unit; 0 switches the danger subtask off.
    k1, k2, gamma : float, default 1, 1, 1
        Parameters of the field, eq. (11) (``k1, k2 >= 0``, ``gamma >= 1``).
    weighting : {"parameter", "length"}, default "parameter"
        The link integral, see :func:`dangerfield.cumulative_field`.
    kp : float or (3,), default 100
        Task stiffness, 1/s² (the closed-loop task is ``ë + Kd ė + Kp e = 0``).
    kd : float or (3,), optional
        Task damping, 1/s. Default ``2 √kp`` (critical damping).
    damping : float, default 10
        ζ of the joint damping ``D = ζ M`` (1/s).
    posture_gain : float, default 0
        κ of a posture stiffness ``κ M (q ⊖ q_rest)`` (1/s², mass-weighted
        like the damping) acting where the damping does (the null space, or
        the whole arm while the task is suspended): 0 is the paper's law; a
        repeated task otherwise drifts in the null space.
    q_rest : (nq,) array_like, optional
        The rest posture. Default ``robot.q_home``.
    switch : {"ramp", "step"}, default "ramp"
        The switch m of eq. (17): a C¹ ramp between (1 − ramp) Δ and Δ, or the
        paper's step (see the module docstring).
    ramp : float, default 0.1
        Width w of the ramp as a fraction of Δ, in (0, 1).
    m_filter : float, optional
        Time constant (s) of a first-order low-pass filter on m; None or 0:
        no filter.
    dt : float, optional
        Control period (s); can also be given per call.
    x_desired : (3,) array_like, optional
        Fixed target of the tool point. Default: the tool point at the first
        call of :meth:`torque` (or after :meth:`reset`). Not with ``trajectory``.
    trajectory : Trajectory or callable, optional
        A time-varying task: ``trajectory(tau) -> (x, dx, ddx)`` in path time
        (see :mod:`dangerfield.trajectory`).
    speed_scaling : bool, default False
        Scale the trajectory's speed to keep the predicted danger at most
        ``speed_threshold`` (needs ``trajectory``).
    speed_threshold : float or (N,), optional
        Default ``(1 − 2 ramp) · thresholds``.
    speed_rate : float, default 2
        Largest |ṡ|, 1/s.
    speed_lag : float, default 0.05
        Time constant (s) with which s follows s*: ṡ = (s* − s)/lag, clipped.

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The controller's copy of the robot's model, with a frame at the tool
        point (id ``tool_frame``), and its workspace.

    Attributes (after each :meth:`torque` call)
    -------------------------------------------
    last_m, last_m_raw : float
        The m applied, and before the filter.
    last_danger, last_static, last_kinetic : (N,) ndarray
        CDF at each worst point r_j and its static and kinetic parts.
    last_danger_vector : (N, 3) ndarray
        CDF⃗(r_j) of eq. (10).
    last_points : (N, 3) ndarray
        The worst points r_j.
    last_obstacle_velocity : (N, 3) ndarray
        The obstacle velocity subtracted for each obstacle.
    last_closest : (N, L, 3) ndarray
        Point of each link closest to each r_j.
    last_distance : (N,) ndarray
        Distance from each obstacle's surface to the robot's link capsules
        (≤ 0: contact).
    last_s, last_s_target : float
        The speed scale applied and s* (1 without speed scaling).
    last_tau : float
        The trajectory's clock τ after the call.
    last_status : str
        ``"ok"``, ``"suspended"`` (m < 1) or ``"contact: obstacle j touches
        link k"``.
    last_x, last_x_desired : (3,) ndarray
        The tool point and its target; ``last_x_error`` their difference.
    last_tau_task, last_tau_subtask : (n,) ndarray
        T_task and T_subtask of eq. (18).
    """

    def __init__(
        self,
        robot: Union["_robots.Robot", str],
        *,
        thresholds: ArrayLike = DEFAULT_THRESHOLD,
        k_F: float = DEFAULT_K_F,
        k1: float = 1.0,
        k2: float = 1.0,
        gamma: float = 1.0,
        weighting: str = "parameter",
        kp: ArrayLike = DEFAULT_KP,
        kd: Optional[ArrayLike] = None,
        damping: float = DEFAULT_DAMPING,
        posture_gain: float = 0.0,
        q_rest: Optional[ArrayLike] = None,
        switch: str = "ramp",
        ramp: float = DEFAULT_RAMP,
        m_filter: Optional[float] = None,
        dt: Optional[float] = None,
        x_desired: Optional[ArrayLike] = None,
        trajectory: Optional[Union[Trajectory, callable]] = None,
        speed_scaling: bool = False,
        speed_threshold: Optional[ArrayLike] = None,
        speed_rate: float = DEFAULT_SPEED_RATE,
        speed_lag: float = DEFAULT_SPEED_LAG,
    ) -> None:
        if isinstance(robot, str):
            robot = _robots.load(robot)
        if not isinstance(robot, _robots.Robot):
            raise TypeError(
                f"robot must be a dangerfield Robot or a name, got {type(robot).__name__}"
            )
        if robot.nv < 3:
            raise ValueError(
                f"the controller's task is the tool point's 3-D position, which needs at least "
                f"3 joints; robot {robot.name!r} has nv = {robot.nv}"
            )
        if robot.n_segments == 0:
            raise ValueError(f"robot {robot.name!r} has no segments (its tool point is its base)")
        self.robot = robot
        self.k1, self.k2, self.gamma, self._w = _core.field_params(k1, k2, gamma, weighting)
        self.weighting = weighting
        if not math.isfinite(self.k2 * self.gamma):
            raise ValueError(
                f"k2 * gamma must be finite (the weight of I2), got k2 = {self.k2!r}, "
                f"gamma = {self.gamma!r}"
            )
        self.k_F = _nonneg(k_F, "k_F")
        self.thresholds = _thresholds(thresholds)
        self.kp = kp
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else kd
        self.damping = _nonneg(damping, "damping")
        self.posture_gain = _nonneg(posture_gain, "posture_gain")
        self.q_rest = np.array(
            robot.q_home if q_rest is None else _robots._vector(q_rest, "q_rest", robot.nq)
        )
        self.q_rest.setflags(write=False)
        if switch not in SWITCHES:
            raise ValueError(f"switch must be one of {SWITCHES}, got {switch!r}")
        self.switch = switch
        self.ramp = _positive(ramp, "ramp")
        if self.ramp >= 1.0:
            raise ValueError(f"ramp must be in (0, 1), got {ramp!r}")
        self.m_filter = (
            None if m_filter is None or float(m_filter) == 0.0 else _positive(m_filter, "m_filter")
        )
        self.dt = None if dt is None else _positive(dt, "dt")
        if x_desired is not None and trajectory is not None:
            raise ValueError("give x_desired or trajectory, not both")
        if trajectory is not None and not isinstance(trajectory, Trajectory):
            trajectory = Trajectory(trajectory)
        self.trajectory = trajectory
        self.speed_scaling = bool(speed_scaling)
        if self.speed_scaling and trajectory is None:
            raise ValueError("speed_scaling needs a trajectory to scale")
        if speed_threshold is None:
            self.speed_threshold = (1.0 - 2.0 * self.ramp) * self.thresholds
        else:
            self.speed_threshold = _thresholds(speed_threshold)
        self.speed_rate = _positive(speed_rate, "speed_rate")
        self.speed_lag = _positive(speed_lag, "speed_lag")
        self._x_desired_init = (
            None if x_desired is None else _robots._vector(x_desired, "x_desired", 3).copy()
        )

        # Own model copy with a frame at the tool point, and own data.
        model = pin.Model(robot.model)
        tip = model.frames[robot.tip_frame]
        tool_placement = tip.placement * pin.SE3(np.eye(3), np.array(robot.tool_offset))
        self.tool_frame = model.addFrame(
            pin.Frame(
                "dangerfield_tool_point", tip.parentJoint, tool_placement, pin.FrameType.OP_FRAME
            )
        )
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = robot.nq, robot.nv
        self.n_links = robot.n_segments

        self._no_rows = np.zeros((0, 13))
        self._no_rows.setflags(write=False)
        self._kinematics = robot.chain_description()
        self._core = self._build_core()
        self._empty_outputs()

        # The tool point frame must be the chain's last point.
        q0 = np.array(robot.q_home, dtype=float)
        pin.forwardKinematics(self.model, self.data, q0)
        pin.updateFramePlacement(self.model, self.data, self.tool_frame)
        pos = self._core.chain_points(q0)
        if not np.allclose(
            self.data.oMf[self.tool_frame].translation, pos[-1], rtol=0.0, atol=1e-12
        ):
            raise TypeError("unsupported Robot object: its tool point could not be reproduced")
        robot.check_chain_points(pos)

    def _build_core(self):
        """The Rust controller (rust/src/control.rs) with the current settings."""
        robot = self.robot
        th = np.atleast_1d(np.asarray(self.thresholds, dtype=float)).tolist()
        speed = (
            np.atleast_1d(np.asarray(self.speed_threshold, dtype=float)).tolist()
            if self.speed_scaling
            else None
        )
        x_init = None if self._x_desired_init is None else self._x_desired_init.tolist()
        return _core.Controller(
            *self._kinematics, robot.point_support, robot.segment_support, robot.link_radii,
            robot.nq, self.k1, self.k2, self.gamma, self._w, self.k_F, th,
            None if self.switch == "step" else self.ramp, self.m_filter,
            self._kp.tolist(), self._kd.tolist(), self.damping, self.posture_gain,
            speed, self.speed_rate, self.speed_lag, x_init,
        )  # fmt: skip

    def _empty_outputs(self):
        L, n = self.n_links, self.nv
        self._out = (
            np.zeros(n), np.zeros(n), np.zeros(n),
            np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0, 0, 0, 0, 0, 0]),
            np.zeros((0, 17)), np.zeros((0, L, 3)), np.zeros(n),
        )  # fmt: skip

    @property
    def thresholds(self):
        """Δ_j: a number or an (N,) array; settable (> 0, inf allowed)."""
        return self._thresholds

    @thresholds.setter
    def thresholds(self, value) -> None:
        self._thresholds = _thresholds(value)
        if hasattr(self, "_core"):
            self._core.set_thresholds(np.atleast_1d(self._thresholds).astype(float).tolist())

    @property
    def kp(self) -> NDArray[np.float64]:
        """Task stiffness (3,), 1/s²; settable (a scalar or (3,), >= 0)."""
        return self._kp

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        self._kp = _gain(value, "kp")
        if hasattr(self, "_core"):
            self._core.set_gains(self._kp.tolist(), self._kd.tolist())

    @property
    def kd(self) -> NDArray[np.float64]:
        """Task damping (3,), 1/s; settable (a scalar or (3,), >= 0)."""
        return self._kd

    @kd.setter
    def kd(self, value: ArrayLike) -> None:
        self._kd = _gain(value, "kd")
        if hasattr(self, "_core"):
            self._core.set_gains(self._kp.tolist(), self._kd.tolist())

    def __repr__(self) -> str:
        return (
            f"DangerFieldController({self.robot.name!r}, thresholds={_fmt(self.thresholds)}, "
            f"k_F={self.k_F:g}, k1={self.k1:g}, k2={self.k2:g}, gamma={self.gamma:g}, "
            f"kp={_fmt(self.kp)}, kd={_fmt(self.kd)}, damping={self.damping:g}, "
            f"switch={self.switch!r}, m_filter={self.m_filter}, "
            f"speed_scaling={self.speed_scaling})"
        )

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the filter state, the default target, the trajectory's clock,
        the speed scale and the last worst points (re-taken at the next call)."""
        self._core.reset()
        self._empty_outputs()

    @property
    def x_desired(self) -> Optional[NDArray[np.float64]]:
        """The fixed target (the tool point at the first call unless given), or None."""
        x = self._core.x_desired
        return None if x is None else np.array(x)

    # ---- the last call's results (views of the arrays it returned)

    @property
    def last_state(self) -> NDArray[np.float64]:
        """The last call's scalars as one (11,) array, columns :data:`STATE`
        (for a loop that logs every step: one reference instead of many)."""
        return self._out[3]

    @property
    def last_table(self) -> NDArray[np.float64]:
        """The last call's per-obstacle results as one (N, 17) array, columns
        :data:`TABLE`."""
        return self._out[4]

    last_tau_subtask = property(lambda self: self._out[1], doc="T_subtask of eq. (18), (n,).")
    last_tau_task = property(
        lambda self: self._out[2], doc="T_task: Jᵀ(A ẍ* + h + p) + Nᵀ(b + g − D q̇), (n,)."
    )
    last_m = property(lambda self: float(self._out[3][STATE["m"]]), doc="The m applied.")
    last_m_raw = property(lambda self: float(self._out[3][STATE["m_raw"]]), doc="m unfiltered.")
    last_s = property(lambda self: float(self._out[3][STATE["s"]]), doc="The speed scale.")
    last_s_target = property(lambda self: float(self._out[3][STATE["s_target"]]), doc="s*.")
    last_tau = property(
        lambda self: float(self._out[3][STATE["clock"]]), doc="The trajectory's clock τ."
    )
    last_x = property(lambda self: self._out[3][STATE["x"]], doc="The tool point, (3,).")
    last_x_desired = property(lambda self: self._out[3][STATE["x_desired"]], doc="Its target.")
    last_x_error = property(
        lambda self: self._out[3][STATE["x_desired"]] - self._out[3][STATE["x"]],
        doc="x_desired − x, (3,).",
    )
    last_points = property(lambda self: self._out[4][:, TABLE["points"]], doc="Worst points.")
    last_obstacle_velocity = property(
        lambda self: self._out[4][:, TABLE["velocity"]], doc="Obstacle velocity subtracted."
    )
    last_danger_vector = property(
        lambda self: self._out[4][:, TABLE["danger_vector"]], doc="CDF⃗(r_j), (N, 3)."
    )
    last_static = property(lambda self: self._out[4][:, TABLE["static"]], doc="Static part.")
    last_kinetic = property(lambda self: self._out[4][:, TABLE["kinetic"]], doc="Kinetic part.")
    last_danger = property(lambda self: self._out[4][:, TABLE["danger"]], doc="CDF(r_j), (N,).")
    last_distance = property(
        lambda self: self._out[4][:, TABLE["distance"]],
        doc="Obstacle to the link capsules, (N,); ≤ 0: contact.",
    )
    last_closest = property(lambda self: self._out[5], doc="Closest link points, (N, L, 3).")
    last_acceleration = property(
        lambda self: self._out[6],
        doc="q̈ = M⁻¹(T − b − g) at the last call's (q, q̇) and torque T, (n,): the joint "
        "acceleration T gives the model (Pinocchio's ``aba``, to rounding), from the "
        "step's own factor of M.",
    )

    # ------------------------------------------------------------------ inputs

    def _obstacle_rows(self, obstacles, radii) -> NDArray[np.float64]:
        if isinstance(obstacles, Obstacles) and radii is None:
            rows = obstacles.rows
        elif obstacles is None and radii is None:
            rows = self._no_rows
        else:
            rows = as_obstacles(obstacles, radii).rows
        th = self._thresholds
        if isinstance(th, np.ndarray) and th.shape[0] != rows.shape[0]:
            raise ValueError(
                f"obstacles must number {th.shape[0]} (one per threshold), got {rows.shape[0]}"
            )
        return rows

    # ------------------------------------------------------------------ model

    def task_model(self, q: ArrayLike, dq: ArrayLike) -> TaskModel:
        """The task-space model (14)–(16) at ``(q, dq)``, computed plainly.

        A reference for tests and inspection (it allocates freely);
        :meth:`torque` computes the same quantities on its fast path.
        """
        q = _robots._vector(q, "q", self.nq)
        dq = _robots._vector(dq, "dq", self.nv)
        model, data, f = self.model, self.data, self.tool_frame
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        nle = pin.nonLinearEffects(model, data, q, dq).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        b = nle - g
        pin.forwardKinematics(model, data, q, dq, np.zeros(self.nv))
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, f, _LWA)[:3].copy()
        dJdq = np.array(pin.getFrameClassicalAcceleration(model, data, f, _LWA).linear)
        pin.updateFramePlacement(model, data, f)
        x = np.array(data.oMf[f].translation)
        Minv = np.linalg.inv(M)
        A = np.linalg.inv(J @ Minv @ J.T)
        Jbar = Minv @ J.T @ A
        N = np.eye(self.nv) - Jbar @ J
        h = Jbar.T @ b - A @ dJdq
        p = Jbar.T @ g
        return TaskModel(M, b, g, J, dJdq, A, Jbar, N, h, p, x, J @ dq)

    # ------------------------------------------------------------------ control

    def torque(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        obstacles: Union[Obstacles, ArrayLike, None] = None,
        x_desired: Optional[ArrayLike] = None,
        *,
        radii: Optional[ArrayLike] = None,
        dt: Optional[float] = None,
        speed_scale: Optional[float] = None,
    ) -> NDArray[np.float64]:
        """Joint torques T of eq. (18), (n,).

        Parameters
        ----------
        q : (nq,) array_like
            Configuration (rad).
        dq : (nv,) array_like
            Joint velocity (rad/s).
        obstacles : Obstacles or (N, 3) array_like, optional
            The obstacles (see :mod:`dangerfield.obstacles`); (N, 3) points at
            rest, or spheres with ``radii``. None: no obstacle (m = 1, no
            subtask).
        x_desired : (3,) array_like, optional
            Target of the tool point for this call (not with a trajectory).
        radii : float or (N,) array_like, optional
            With (N, 3) ``obstacles``: they are spheres with these radii (m).
        dt : float, optional
            Control period (s); default the constructor's.
        speed_scale : float, optional
            Impose the trajectory's speed scale s ∈ [0, 1] for this period
            (instead of speed scaling's, or of 1).

        Raises
        ------
        ValueError
            A wrong shape or a non-finite value in any input (the message
            names it), a period missing where it is needed, or a state at which
            the torque cannot be computed (a kinematic singularity of the task;
            never a non-finite torque).
        """
        # float64 arrays of the right shape pass as they are: the core checks
        # them (and every array below) for non-finite numbers before any
        # arithmetic of its own, naming the argument (Pinocchio, which sees
        # them first, only propagates NaN).
        q = _check_shape(q, "q", self.nq)
        dq = _check_shape(dq, "dq", self.nv)
        rows = self._obstacle_rows(obstacles, radii)
        point = None
        if x_desired is not None:
            if self.trajectory is not None:
                raise ValueError("x_desired cannot be given to a controller with a trajectory")
            point = _robots._vector(x_desired, "x_desired", 3)
        if dt is None:
            dt = self.dt
        elif not (isinstance(dt, float) and dt > 0 and math.isfinite(dt)):
            dt = _positive(dt, "dt")
        if dt is None and (
            self.m_filter is not None or self.trajectory is not None or self.speed_scaling
        ):
            raise ValueError(
                "this controller needs the control period (a filter on m, a trajectory or "
                "speed scaling): give dt= to the constructor or to torque()"
            )
        if speed_scale is not None:
            s = float(speed_scale)
            if not (0.0 <= s <= 1.0):
                raise ValueError(f"speed_scale must be in [0, 1], got {speed_scale!r}")
            speed_scale = s
        # Pinocchio: M and b + g; everything after is one Rust call (which
        # takes the joint Jacobian and J̇q̇ along the chain itself).
        model, data = self.model, self.data
        M = pin.crba(model, data, q)
        nle = pin.nonLinearEffects(model, data, q, dq)
        posture = pin.difference(model, self.q_rest, q) if self.posture_gain else None
        path = None
        if self.trajectory is not None:  # sampled at the clock the last step left
            path = self.trajectory.sample(float(self._out[3][_CLOCK]))
        out = self._core.step(
            q, dq, M, nle, None, None, posture, rows, point, path, dt, speed_scale
        )
        self._out = out
        return out[0]

    def rollout(self, q: ArrayLike, dq: ArrayLike, obstacles: ArrayLike) -> Rollout:
        """Closed-loop samples of the controller on the robot's own dynamics.

        One sample per entry of ``obstacles``, each a control period ``dt``
        (the constructor's): at (q, q̇) the step :meth:`torque` would take
        (with M and b + g from ``rust/src/dynamics.rs``, which equal
        Pinocchio's ``crba`` and ``nonLinearEffects`` to rounding, instead of
        Pinocchio's calls), then semi-implicit Euler with the step's
        q̈ = M⁻¹(T − b − g): ``q̇ += dt q̈``, ``q += dt q̇``. The whole loop
        runs in Rust (``rust/src/simulation.rs``), calling back into Python
        only for the trajectory's samples. The controller's state (clock,
        filter, speed scale, worst points) carries on from call to call, so
        a run may be cut into pieces; the ``last_*`` attributes keep
        describing the last :meth:`torque` call.

        Parameters
        ----------
        q : (nq,) array_like
            Configuration at the first sample (rad).
        dq : (nv,) array_like
            Joint velocity at the first sample (rad/s).
        obstacles : (S, N, 13) array_like
            The obstacles' rows (:attr:`dangerfield.Obstacles.rows`) at each
            sample.

        Returns
        -------
        Rollout
            ``q``, ``dq``, ``tau`` (S', n), ``state`` (S', 11) and ``table``
            (S', N, 17) per sample recorded (as :attr:`last_state` and
            :attr:`last_table`), the state after the last (``q_next``,
            ``dq_next``), and ``stopped``: None, or (sample, finite,
            message) where the loop stopped early (S' = sample) because
            the state stopped being finite or the controller failed.

        Raises
        ------
        ValueError
            A model with a joint ``rust/src/dynamics.rs`` does not cover
            (:meth:`dangerfield.Robot.rigid_bodies` is None), no control
            period, or a bad shape or value in the inputs (named).
        """
        bodies = self.robot.rigid_bodies()
        if bodies is None:
            raise ValueError(
                f"rollout needs a model of revolute and prismatic joints only; "
                f"{self.robot.name!r} has others (simulate it with torque() and Pinocchio)"
            )
        if self.dt is None:
            raise ValueError("rollout needs the control period: give dt= to the constructor")
        q = _check_shape(q, "q", self.nq)
        dq = _check_shape(dq, "dq", self.nv)
        arr = Obstacles.check_series(obstacles)
        th = self._thresholds
        if isinstance(th, np.ndarray) and arr.shape[1] != th.shape[0]:
            raise ValueError(
                f"obstacles must number {th.shape[0]} (one per threshold), got {arr.shape[1]}"
            )
        path = None if self.trajectory is None else self.trajectory.sample
        return Rollout(*self._core.simulate(bodies, q, dq, arr, path, float(self.dt), self.q_rest))

    @property
    def last_status(self) -> str:
        """``"ok"``, ``"suspended"`` (m < 1) or ``"contact: obstacle j touches
        link k (distance d m)"`` (the first obstacle in contact)."""
        table = self._out[4]
        d, near = TABLE["distance"], TABLE["nearest"]
        if table.shape[0] and table[:, d].min() <= 0.0:
            j = int(np.argmin(table[:, d] > 0.0))
            return (
                f"contact: obstacle {j} touches link {int(table[j, near])} "
                f"(distance {float(table[j, d]):.3g} m)"
            )
        return "ok" if self._out[3][0] == 1.0 else "suspended"


def _fmt(value) -> str:
    if isinstance(value, np.ndarray):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}"
