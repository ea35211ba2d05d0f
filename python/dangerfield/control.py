"""Danger-field based control of a redundant manipulator (Section V of the paper).

:class:`DangerFieldController` implements the control law of Lacevic & Rocco
(IROS 2010), eqs. (13)–(19), on a :class:`dangerfield.robots.Robot`:

* the task: hold the tool point at ``x_desired`` with an operational-space PD
  controller on the task-space model (14)–(16);
* the subtask: virtual forces ``F = k_F · CDF⃗(r_j)`` (eqs. 10, 19) at every
  link's point closest to every obstacle;
* the switch ``m`` of eq. (17), optionally low-pass filtered, which suspends
  the task while the danger at some obstacle exceeds its threshold.

The control law
---------------
With ``M``, ``b``, ``g`` of eq. (13) (Pinocchio's ``crba``, ``nonLinearEffects``
and ``computeGeneralizedGravity``), ``J`` the tool point's 3 × n translational
Jacobian (world-aligned), ``J̇q̇`` its classical acceleration at ``q̈ = 0``::

    A  = (J M⁻¹ Jᵀ)⁻¹                       (14)
    J̄  = M⁻¹ Jᵀ A,   N = I − J̄ J            dynamically consistent inverse, projector
    h  = J̄ᵀ b − A J̇q̇,   p = J̄ᵀ g            (15), (16)

    ẍ* = Kp (x_d − x) − Kd ẋ                the task's desired acceleration
    T_task    = Jᵀ (A ẍ* + h + p) + Nᵀ (b + g − D q̇)
    T_subtask = Σ_j Σ_k J(q, j, k)ᵀ k_F CDF⃗(r_j)                        (19)
    T = m T_task + [(1 − m) I + m Nᵀ] T_subtask + (1 − m)(b + g − D q̇)  (18)

``D = ζ M`` is a mass-weighted joint damping (``damping`` = ζ, in 1/s). Two
terms are added to the paper's (18), and both are needed by a real arm:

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
in the null space; with ``m = 0`` it is ``M q̈ = T_subtask − D q̇``.

The sign of the virtual force
-----------------------------
``CDF⃗(r_j)`` (eq. 10) points along ∇CDF, towards rising danger, which at an
obstacle near the robot is towards the robot. Applied *at the robot's* closest
point, a force along it points from the obstacle to the robot and pushes the
robot away from the obstacle. So ``F_k = +k_F · CDF⃗(r_j)`` with ``k_F > 0``,
as printed; ``tests/test_control.py`` checks that a pure subtask torque moves
the closest point away.

Obstacles
---------
``obstacles`` are the points ``r_j`` of eq. (17): the points of the obstacles
nearest the robot. With ``radii=`` they are instead sphere centres, and the
controller evaluates the field at each sphere's point nearest the robot (the
centre moved by its radius towards the robot's closest point; if a sphere
reaches the robot that point is on the robot, the danger is ``+inf`` and the
task is suspended). ``J(q, j, k)`` is the Jacobian of the material point of link
``k`` closest to obstacle ``j`` (to the sphere, i.e. to its centre).

The filter and the control period
---------------------------------
``m_filter = τ`` (seconds) passes the raw switch of eq. (17) through the
first-order low-pass ``τ ṁ = m_raw − m``, discretised exactly:
``m ← m + (1 − e^(−dt/τ)) (m_raw − m)``. The first call starts it at ``m_raw``.
The period ``dt`` is given to the constructor (``dt=0.001``) or to each
:meth:`~DangerFieldController.torque` call (which takes precedence). Without a
filter ``dt`` is not needed and ``m`` is exactly 0 or 1.

Cost
----
One :meth:`~DangerFieldController.torque` call runs Pinocchio's ``crba``,
``computeMinverse``, ``nonLinearEffects``, ``forwardKinematics`` with
``q̈ = 0`` and ``computeJointJacobians`` on its result, reads the L + 1 chain
points (:attr:`dangerfield.robots.Robot.chain_points`) from the joint
placements, makes one call of the Rust core for the whole subtask
(``_core.chain_subtask``: chain point velocities, closest points, the spheres'
nearest points, CDF and ∇CDF, CDF⃗ and T_subtask of eq. 19), and solves the
3 × 3 task-space system by cofactors; about ten small numpy operations in all
(≈ 30 µs for the Panda with 3 obstacles, ≈ 9 times the bare Pinocchio pass of
a torque controller; ``benches/test_bench_control.py``). Float64 arrays of the
right shapes are not scanned for NaN up front: Pinocchio propagates it, the
Rust core rejects non-finite obstacles and radii, and a failed call re-checks
the inputs so that the ``ValueError`` names the bad one. The controller owns
a copy of the robot's model (with a frame added at the tool point) and its own
``pinocchio.Data``, so it does not disturb ``robot.data``; use one controller
per thread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import robots as _robots

__all__ = ["DangerFieldController", "TaskModel"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Defaults (see :class:`DangerFieldController`).
DEFAULT_THRESHOLD = 20.0
DEFAULT_K_F = 1.0
DEFAULT_KP = 100.0
DEFAULT_DAMPING = 10.0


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


def _nonneg(value: object, name: str, *, allow_inf: bool = False) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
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


class DangerFieldController:
    """Kinetostatic danger field control, eqs. (14)–(19) (see the module docstring).

    Parameters
    ----------
    robot : Robot or str
        A :class:`dangerfield.robots.Robot`, or a name/URDF path for
        :func:`dangerfield.robots.load`. Its task is the tool point's position
        (m = 3 task coordinates).
    thresholds : float or (N,) array_like, default 20
        Δ_j of eq. (17), in field units; ``inf`` never suspends the task. An
        array fixes the number of obstacles N.
    k_F : float, default 1
        Gain of the virtual force ``F = k_F · CDF⃗(r_j)`` (eq. 19), newtons per
        field unit; 0 switches the danger subtask off.
    k1, k2, gamma : float, default 1, 1, 1
        Parameters of the field, eq. (11) (``k1, k2 >= 0``, ``gamma >= 1``).
    weighting : {"parameter", "length"}, default "parameter"
        The link integral, see :func:`dangerfield.cumulative_field`.
    kp : float or (3,), default 100
        Task stiffness, 1/s² (the closed-loop task is ``ë + Kd ė + Kp e = 0``,
        so ``kp = ω²``; 100 gives ω = 10 rad/s).
    kd : float or (3,), optional
        Task damping, 1/s. Default ``2 √kp`` (critical damping).
    damping : float, default 10
        ζ of the joint damping ``D = ζ M`` (1/s), applied in the null space
        while the task runs and to the whole arm while it is suspended.
    m_filter : float, optional
        Time constant (s) of the first-order low-pass filter on m; None or 0:
        no filter. Needs ``dt``.
    dt : float, optional
        Control period (s), for the filter; can also be given per call.
    x_desired : (3,) array_like, optional
        Target of the tool point. Default: the tool point at the first call of
        :meth:`torque` (or after :meth:`reset`).

    Attributes (after each :meth:`torque` call)
    -------------------------------------------
    last_m : float
        The m applied (filtered if there is a filter).
    last_m_raw : float
        m of eq. (17) before the filter.
    last_danger : (N,) ndarray
        CDF at each obstacle point r_j.
    last_danger_vector : (N, 3) ndarray
        CDF⃗(r_j) of eq. (10).
    last_points : (N, 3) ndarray
        The field points r_j (the obstacles, or the spheres' nearest points).
    last_closest : (N, L, 3) ndarray
        Point of each link closest to each obstacle.
    last_distance : (N,) ndarray
        Distance from each r_j to the robot.
    last_x : (3,) ndarray
        The tool point; ``last_x_error`` = ``x_desired − last_x``.
    last_tau_task, last_tau_subtask : (n,) ndarray
        T_task and T_subtask of eq. (18).

    Each call sets new arrays (never views of a workspace that a later call
    overwrites); the empty ones of a call without obstacles are shared and
    read-only.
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
        m_filter: Optional[float] = None,
        dt: Optional[float] = None,
        x_desired: Optional[ArrayLike] = None,
    ) -> None:
        if isinstance(robot, str):
            robot = _robots.load(robot)
        if not isinstance(robot, _robots.Robot):
            raise TypeError(
                f"robot must be a dangerfield Robot or a name, got {type(robot).__name__}"
            )
        self.robot = robot
        self.k1, self.k2, self.gamma, self._w = _core.field_params(k1, k2, gamma, weighting)
        self.weighting = weighting
        self.k_F = _nonneg(k_F, "k_F")
        self.thresholds = _thresholds(thresholds)
        self.kp = kp
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else kd
        self.damping = _nonneg(damping, "damping")
        self.m_filter = (
            None if m_filter is None or float(m_filter) == 0.0 else _positive(m_filter, "m_filter")
        )
        self.dt = None if dt is None else _positive(dt, "dt")
        self._x_desired_init = (
            None if x_desired is None else _robots._vector(x_desired, "x_desired", 3).copy()
        )
        self.x_desired: Optional[NDArray[np.float64]] = (
            None if self._x_desired_init is None else self._x_desired_init.copy()
        )

        # Own model copy with a frame at the tool point, and own data.
        model = pin.Model(robot.model)
        tip = model.frames[robot.tip_frame]
        tool_placement = tip.placement * pin.SE3(np.eye(3), np.array(robot.tool_offset))
        self._tool_frame = model.addFrame(
            pin.Frame(
                "dangerfield_tool_point", tip.parentJoint, tool_placement, pin.FrameType.OP_FRAME
            )
        )
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = robot.nq, robot.nv

        # The chain (Robot.chain_points): L + 1 points, each fixed in a joint's body.
        chain_points = robot.chain_points
        self._points = [
            (int(j), None if not np.any(off) else np.array(off, dtype=float))
            for j, off in chain_points
        ]
        self._n_points = len(self._points)
        self.n_links = self._n_points - 1
        nv = self.nv
        support = np.zeros((model.njoints, nv))
        for j in range(1, model.njoints):
            for s in model.supports[j][1:]:
                jm = model.joints[s]
                support[j, jm.idx_v : jm.idx_v + jm.nv] = 1.0
        # (P, nv) / (L, nv): which dofs move each chain point / each link.
        self._point_support = np.ascontiguousarray(support[[j for j, _ in self._points]])
        self._seg_support = np.ascontiguousarray(support[np.asarray(robot.segment_joints)])

        # Workspace.
        L = self.n_links
        self._zeros = np.zeros(nv)
        self._zeros.setflags(write=False)
        self._no_points = np.zeros((0, 3))
        self._no_values = np.zeros(0)
        self._no_closest = np.zeros((0, L, 3))
        for a in (self._no_points, self._no_values, self._no_closest):
            a.setflags(write=False)
        self._last_parts = None
        self.last_m = 1.0
        self.last_m_raw = 1.0
        self._m_state: Optional[float] = None
        self.last_danger = np.zeros(0)
        self.last_danger_vector = np.zeros((0, 3))
        self.last_points = np.zeros((0, 3))
        self.last_closest = np.zeros((0, L, 3))
        self.last_distance = np.zeros(0)
        self.last_x = np.zeros(3)
        self.last_x_error = np.zeros(3)
        self.last_tau_subtask = np.zeros(nv)

        # The tool point frame must be the chain's last point.
        q0 = np.array(robot.q_home, dtype=float)
        pin.forwardKinematics(self.model, self.data, q0)
        expected = robot.segment_points(q0)
        pos = self._chain_positions()
        if expected.shape != pos.shape or not np.allclose(expected, pos, atol=1e-12):
            raise TypeError("unsupported Robot object: its chain points could not be reproduced")
        pin.updateFramePlacement(self.model, self.data, self._tool_frame)
        if not np.allclose(self.data.oMf[self._tool_frame].translation, expected[-1], atol=1e-12):
            raise TypeError("unsupported Robot object: its tool point could not be reproduced")

    @property
    def kp(self) -> NDArray[np.float64]:
        """Task stiffness (3,), 1/s²; settable (a scalar or (3,), >= 0)."""
        return self._kp

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        self._kp = _gain(value, "kp")
        self._kp3 = tuple(self._kp.tolist())

    @property
    def kd(self) -> NDArray[np.float64]:
        """Task damping (3,), 1/s; settable (a scalar or (3,), >= 0)."""
        return self._kd

    @kd.setter
    def kd(self, value: ArrayLike) -> None:
        self._kd = _gain(value, "kd")
        self._kd3 = tuple(self._kd.tolist())

    def __repr__(self) -> str:
        return (
            f"DangerFieldController({self.robot.name!r}, thresholds={_fmt(self.thresholds)}, "
            f"k_F={self.k_F:g}, k1={self.k1:g}, k2={self.k2:g}, gamma={self.gamma:g}, "
            f"kp={_fmt(self.kp)}, kd={_fmt(self.kd)}, damping={self.damping:g}, "
            f"m_filter={self.m_filter})"
        )

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the filter state and the default target (re-taken at the next call)."""
        self._m_state = None
        self.x_desired = None if self._x_desired_init is None else self._x_desired_init.copy()

    def _chain_positions(self) -> NDArray[np.float64]:
        """The chain points (P, 3) from ``data.oMi`` (kinematics already run)."""
        # tolist() once: indexing the placements one by one costs ~1 µs each.
        oMi = self.data.oMi.tolist()
        return np.array(
            [oMi[j].translation if loc is None else oMi[j].act(loc) for j, loc in self._points]
        )

    # ------------------------------------------------------------------ inputs

    def _obstacles(self, obstacles, radii, *, lean: bool = False):
        """Checked (N, 3) obstacles and (N,) radii or None.

        With ``lean``, float64 arrays of the right shapes pass without the
        finiteness and sign checks (see :meth:`torque`).
        """
        if obstacles is None:
            pts = self._no_points
        elif (
            type(obstacles) is np.ndarray
            and obstacles.dtype == np.float64
            and obstacles.ndim == 2
            and obstacles.shape[1] == 3
            and (lean or math.isfinite(obstacles.sum()))
        ):
            pts = obstacles
        else:
            pts = _robots._real_array(obstacles, "obstacles")
            if pts.shape == (3,):
                pts = pts.reshape(1, 3)
            elif pts.shape == (0,):
                pts = pts.reshape(0, 3)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise ValueError(f"obstacles must have shape (N, 3) or (3,), got {pts.shape}")
        n = pts.shape[0]
        if isinstance(self.thresholds, np.ndarray) and self.thresholds.shape[0] != n:
            raise ValueError(
                f"obstacles must have {self.thresholds.shape[0]} rows (one per threshold), "
                f"got shape {pts.shape}"
            )
        if radii is not None and not (
            type(radii) is np.ndarray
            and radii.dtype == np.float64
            and radii.shape == (n,)
            and (lean or (radii.min(initial=0.0) >= 0.0 and math.isfinite(radii.sum())))
        ):
            r = _robots._real_array(np.atleast_1d(radii), "radii")
            if r.shape == (1,) and np.ndim(radii) == 0:
                r = np.full(n, float(r[0]))
            if r.shape != (n,):
                raise ValueError(f"radii must be a scalar or have shape ({n},), got {r.shape}")
            if np.any(r < 0):
                raise ValueError(f"radii must be >= 0, got {r.tolist()}")
            radii = r
        return pts, radii

    # ------------------------------------------------------------------ model

    def task_model(self, q: ArrayLike, dq: ArrayLike) -> TaskModel:
        """The task-space model (14)–(16) at ``(q, dq)``, computed plainly.

        A reference for tests and inspection (it allocates freely);
        :meth:`torque` computes the same quantities on its fast path.
        """
        q = _robots._vector(q, "q", self.nq)
        dq = _robots._vector(dq, "dq", self.nv)
        model, data, f = self.model, self.data, self._tool_frame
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
        obstacles: Optional[ArrayLike] = None,
        x_desired: Optional[ArrayLike] = None,
        *,
        radii: Optional[ArrayLike] = None,
        dt: Optional[float] = None,
    ) -> NDArray[np.float64]:
        """Joint torques T of eq. (18), (n,).

        Parameters
        ----------
        q : (nq,) array_like
            Configuration (rad).
        dq : (nv,) array_like
            Joint velocity (rad/s).
        obstacles : (N, 3) or (3,) array_like, optional
            The obstacle points r_j nearest the robot (world frame, m), or
            sphere centres when ``radii`` is given. None or (0, 3): no obstacle
            (m = 1, no subtask).
        x_desired : (3,) array_like, optional
            Target of the tool point for this call. Default: the controller's
            ``x_desired`` (the tool point at the first call unless given).
        radii : float or (N,) array_like, optional
            The obstacles are spheres with these radii (m); see the module
            docstring.
        dt : float, optional
            Control period (s) for the m filter; default the constructor's.

        Raises
        ------
        ValueError
            A wrong shape or a non-finite value in q, dq, obstacles, radii or
            x_desired (the message names it), or a filter without a period.
        """
        # Float64 arrays of the right shapes pass unchecked for finiteness (and
        # radii for sign): Pinocchio propagates NaN, the Rust core rejects
        # non-finite obstacles, radii, velocities and Jacobians, and the torque
        # is checked. Only when something fails are the inputs checked in full,
        # for a message that names the bad one.
        q = _check_shape(q, "q", self.nq)
        dq = _check_shape(dq, "dq", self.nv)
        pts, radii = self._obstacles(obstacles, radii, lean=True)
        if x_desired is not None:
            x_desired = _robots._vector(x_desired, "x_desired", 3)
        if dt is None:
            dt = self.dt
        elif not (isinstance(dt, float) and dt > 0 and math.isfinite(dt)):
            dt = _positive(dt, "dt")
        if self.m_filter is not None and dt is None:
            raise ValueError(
                "m_filter needs the control period: give dt= to the constructor or to torque()"
            )
        try:
            return self._torque(q, dq, pts, radii, x_desired, dt)
        except ValueError:
            _recheck(q, dq, pts, radii)  # raises for a non-finite input
            raise

    def _torque(
        self,
        q: NDArray[np.float64],
        dq: NDArray[np.float64],
        pts: NDArray[np.float64],
        radii: Optional[NDArray[np.float64]],
        x_desired: Optional[NDArray[np.float64]],
        dt: Optional[float],
    ) -> NDArray[np.float64]:
        """:meth:`torque` on checked inputs (the simulation's fast path).

        ``q`` (nq,), ``dq`` (nv,) finite float64; ``pts`` (N, 3) finite float64
        (N matching the thresholds); ``radii`` None or (N,) finite, >= 0;
        ``x_desired`` None or (3,) finite; ``dt`` None or > 0 (not None with a
        filter). Nothing here re-checks them.
        """
        model, data = self.model, self.data
        # Dynamics first (they rewrite the kinematics in data with q̈ = 0 and
        # gravity), then the kinematics with q̈ = 0 (data.a = bias
        # accelerations) and the world-frame joint Jacobians data.J. Pinocchio
        # returns M, M⁻¹ and b + g as fresh arrays.
        M = pin.crba(model, data, q)
        Minv = pin.computeMinverse(model, data, q)
        nle = pin.nonLinearEffects(model, data, q, dq)
        pin.forwardKinematics(model, data, q, dq, self._zeros)
        pos = self._chain_positions()
        f = self._tool_frame
        dJdq = pin.getFrameClassicalAcceleration(model, data, f, _LWA).linear
        pin.computeJointJacobians(model, data)
        J = pin.getFrameJacobian(model, data, f, _LWA)[:3]  # (3, nv)

        x = pos[-1]  # the tool point is the chain's last point

        # ---- danger subtask (eqs. 10, 17, 19), in one call of the Rust core:
        # chain point velocities, closest points, the spheres' nearest points,
        # CDF and ∇CDF there, CDF⃗ and T_subtask = Σ_j Σ_k J(q, j, k)ᵀ k_F CDF⃗(r_j).
        if pts.shape[0]:
            closest, field_pts, distance, values, dvec, tau_sub = _core.chain_subtask(
                pts,
                radii,
                pos,
                data.J,
                dq,
                self._point_support,
                self._seg_support,
                self.k_F,
                self.k1,
                self.k2,
                self.gamma,
                self._w,
            )
            th = self.thresholds
            if type(th) is float:
                m_raw = 1.0 if values.max() <= th else 0.0
            else:
                m_raw = 1.0 if bool((values <= th).all()) else 0.0
        else:
            field_pts = pts
            values = self._no_values
            dvec = self._no_points
            closest = self._no_closest
            distance = self._no_values
            m_raw = 1.0
            tau_sub = self._zeros

        # ---- switch (eq. 17) and filter
        if self.m_filter is None or self._m_state is None:
            m = m_raw
        else:
            alpha = -math.expm1(-dt / self.m_filter)  # type: ignore[operator]
            m = self._m_state + alpha * (m_raw - self._m_state)
        self._m_state = m

        # ---- task (eqs. 14–16) and the law (18), as
        # T = b + g + u + m Jᵀ A (ẍ* − J̇q̇ − J M⁻¹ u),  u = T_subtask − D q̇
        # (J̄ᵀ u = A J M⁻¹ u, so [(1 − m) I + m Nᵀ] u = u − m Jᵀ A J M⁻¹ u).
        if self.x_desired is None:
            self.x_desired = x.copy()
        xd = self.x_desired if x_desired is None else x_desired
        MiJt = Minv @ J.T  # (n, 3)
        S = J @ MiJt  # A⁻¹
        err = xd - x
        # ẍ* − J̇q̇ = Kp e − Kd ẋ − J̇q̇, in Python floats (3-vectors).
        kp0, kp1, kp2 = self._kp3
        kd0, kd1, kd2 = self._kd3
        e0, e1, e2 = err.tolist()
        v0, v1, v2 = (J @ dq).tolist()
        a0, a1, a2 = dJdq.tolist()
        w0 = (kp0 * e0 - kd0 * v0 - a0, kp1 * e1 - kd1 * v1 - a1, kp2 * e2 - kd2 * v2 - a2)
        d_dq = self.damping * (M @ dq)  # D q̇
        u = tau_sub - d_dq
        if m == 0.0:
            tau = nle + u
        else:
            s0, s1, s2 = (u @ MiJt).tolist()  # J M⁻¹ u
            y = _solve3(S, w0[0] - s0, w0[1] - s1, w0[2] - s2)  # A (ẍ* − J̇q̇ − J M⁻¹ u)
            tau = nle + u + (J.T @ y if m == 1.0 else m * (J.T @ y))
        if not math.isfinite(tau @ tau):
            raise ValueError(
                "the torque is not finite although q, dq and the obstacles are: the state or "
                "the gains are out of range (a diverging simulation?)"
            )

        self.last_m = m
        self.last_m_raw = m_raw
        self.last_danger = values
        self.last_danger_vector = dvec
        self.last_points = field_pts
        self.last_closest = closest
        self.last_distance = distance
        self.last_x = x
        self.last_x_error = err
        self.last_tau_subtask = tau_sub
        self._last_parts = (nle, J, MiJt, S, w0, d_dq)
        return tau

    @property
    def last_tau_task(self) -> NDArray[np.float64]:
        """T_task of the last call: Jᵀ(A ẍ* + h + p) + Nᵀ(b + g − D q̇), (n,)."""
        if self._last_parts is None:
            return np.zeros(self.nv)
        nle, J, MiJt, S, w0, d_dq = self._last_parts
        # Jᵀ(h + p) + Nᵀ(b + g) = b + g, and Nᵀ D q̇ = D q̇ − Jᵀ A J M⁻¹ D q̇.
        s0, s1, s2 = (d_dq @ MiJt).tolist()
        return nle - d_dq + J.T @ _solve3(S, w0[0] + s0, w0[1] + s1, w0[2] + s2)


def _recheck(q, dq, pts, radii) -> None:
    """Raise the ValueError of the first non-finite (or negative radius) input."""
    _robots._real_array(q, "q")
    _robots._real_array(dq, "dq")
    _robots._real_array(pts, "obstacles")
    if radii is not None:
        r = _robots._real_array(radii, "radii")
        if np.any(r < 0):
            raise ValueError(f"radii must be >= 0, got {r.tolist()}")


def _solve3(S: NDArray[np.float64], x: float, y: float, z: float) -> NDArray[np.float64]:
    """``S⁻¹ (x, y, z)`` for a 3 × 3 ``S`` by cofactors, in Python floats (a
    fraction of the cost of ``np.linalg.solve`` on so small a system).

    ``S = J M⁻¹ Jᵀ`` is symmetric positive definite away from singularities;
    a singular ``S`` (the tool point at a kinematic singularity) raises
    ``ValueError``.
    """
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A = e * i - f * h
    B = f * g - d * i
    C = d * h - e * g
    det = a * A + b * B + c * C
    if not (abs(det) > 1e-300 and math.isfinite(det)):
        raise ValueError(
            "the tool point's task-space inertia is singular (J M⁻¹ Jᵀ has determinant "
            f"{det!r}): the arm is at a kinematic singularity or the state is not finite"
        )
    r = 1.0 / det
    return np.array(
        [
            (A * x + (c * h - b * i) * y + (b * f - c * e) * z) * r,
            (B * x + (a * i - c * g) * y + (c * d - a * f) * z) * r,
            (C * x + (b * g - a * h) * y + (a * e - b * d) * z) * r,
        ]
    )


def _thresholds(value: ArrayLike) -> Union[float, NDArray[np.float64]]:
    """Δ_j: a number >= 0 (``inf`` allowed) or an (N,) array of them."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"thresholds must be a number or an (N,) array, got {value!r}") from None
    if arr.ndim > 1:
        raise ValueError(f"thresholds must be a scalar or have shape (N,), got {arr.shape}")
    if np.any(np.isnan(arr)) or np.any(arr < 0):
        raise ValueError(f"thresholds must be >= 0 (inf allowed), got {arr.tolist()}")
    return float(arr) if arr.ndim == 0 else arr


def _positive(value: object, name: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _fmt(value) -> str:
    if isinstance(value, np.ndarray):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}"
