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
One :meth:`~DangerFieldController.torque` call runs five Pinocchio algorithms
(``crba``, ``computeMinverse``, ``nonLinearEffects``, ``forwardKinematics``
with ``q̈ = 0`` and ``computeJointJacobians`` on its result), one batch call of the
Rust field kernel for all obstacles, and a fixed number of small numpy
operations; nothing loops over obstacles and the only loop over links reads
the L + 1 joint placements. The controller owns a copy of the robot's model
(with a frame added at the tool point) and its own ``pinocchio.Data``, so it
does not disturb ``robot.data``; use one controller per thread.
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
from .field import _params

__all__ = ["DangerFieldController", "TaskModel"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# The Levi-Civita symbol: einsum("ijk,...j,...k->...i", _EPS, a, b) is a × b,
# several times faster than np.cross on small arrays.
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0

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
        self.k1, self.k2, self.gamma, self._w = _params(k1, k2, gamma, weighting)
        self.weighting = weighting
        self.k_F = _nonneg(k_F, "k_F")
        self.thresholds = _thresholds(thresholds)
        self.kp = _gain(kp, "kp")
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else _gain(kd, "kd")
        self.damping = _nonneg(damping, "damping")
        self.m_filter = None if m_filter is None or float(m_filter) == 0.0 else _positive(
            m_filter, "m_filter"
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

        # The chain (see robots.Robot): L + 1 points, each fixed in a joint's body.
        try:
            point_joints = [int(j) for j in robot._point_joints]
            point_local = np.array(robot._point_local, dtype=float).reshape(-1, 3)
        except AttributeError as exc:  # pragma: no cover - robots.py changed
            raise TypeError(f"unsupported Robot object (no chain description): {exc}") from None
        self._point_joints = point_joints
        self._point_local = [None if not np.any(p) else p.copy() for p in point_local]
        self._points = list(zip(self._point_joints, self._point_local))
        self._n_points = len(point_joints)
        self.n_links = self._n_points - 1
        nv = self.nv
        support = np.zeros((model.njoints, nv))
        for j in range(1, model.njoints):
            for s in model.supports[j][1:]:
                jm = model.joints[s]
                support[j, jm.idx_v : jm.idx_v + jm.nv] = 1.0
        self._point_support_T = np.ascontiguousarray(support[point_joints].T)  # (nv, P)
        # (L, nv): which joints move each link
        self._seg_support = np.ascontiguousarray(support[np.asarray(robot.segment_joints)])
        self._seg_support_T = np.ascontiguousarray(self._seg_support.T)  # (nv, L)
        self._seg_count = self._seg_support.sum(axis=0)  # (nv,)

        # Workspace.
        P, L = self._n_points, self.n_links
        self._pos = np.zeros((P, 3))
        self._zeros = np.zeros(nv)
        self._zeros.setflags(write=False)
        self._no_points = np.zeros((0, 3))
        self._no_values = np.zeros(0)
        self._no_closest = np.zeros((0, L, 3))
        self._rows_cache = np.arange(1)
        self._ones_cache = np.ones(1)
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

        # The chain description is private to robots.py: check it once.
        q0 = np.array(robot.q_home, dtype=float)
        pin.forwardKinematics(self.model, self.data, q0)
        self._fill_positions()
        expected = robot.segment_points(q0)
        if expected.shape != self._pos.shape or not np.allclose(expected, self._pos, atol=1e-12):
            raise TypeError("unsupported Robot object: its chain points could not be reproduced")
        pin.updateFramePlacement(self.model, self.data, self._tool_frame)
        if not np.allclose(self.data.oMf[self._tool_frame].translation, expected[-1], atol=1e-12):
            raise TypeError("unsupported Robot object: its tool point could not be reproduced")
        # The distance between consecutive chain points does not depend on q.
        e = self._pos[1:] - self._pos[:-1]
        self._inv_len2 = 1.0 / np.einsum("lk,lk->l", e, e)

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

    def _fill_positions(self) -> None:
        # tolist() once: indexing the placements one by one costs ~1 µs each.
        oMi, pos = self.data.oMi.tolist(), self._pos
        for i, (j, loc) in enumerate(self._points):
            pos[i] = oMi[j].translation if loc is None else oMi[j].act(loc)

    # ------------------------------------------------------------------ inputs

    def _obstacles(self, obstacles, radii):
        if obstacles is None:
            pts = self._no_points
        elif (
            type(obstacles) is np.ndarray
            and obstacles.dtype == np.float64
            and obstacles.ndim == 2
            and obstacles.shape[1] == 3
            and math.isfinite(obstacles.sum())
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
            and radii.min(initial=0.0) >= 0.0
            and math.isfinite(radii.sum())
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
        q = _check_shape(q, "q", self.nq)
        dq = _check_shape(dq, "dq", self.nv)
        # q @ q is NaN or inf iff q is not finite (barring |q| > 1e154), and cheap.
        if not (math.isfinite(q @ q) and math.isfinite(dq @ dq)):
            q = _robots._vector(q, "q", self.nq)
            dq = _robots._vector(dq, "dq", self.nv)
        pts, radii = self._obstacles(obstacles, radii)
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

        model, data = self.model, self.data
        # Dynamics first (they rewrite the kinematics in data with q̈ = 0 and
        # gravity), then the kinematics with q̈ = 0 (data.a = bias
        # accelerations) and the world-frame joint Jacobians data.J.
        M = pin.crba(model, data, q)
        Minv = pin.computeMinverse(model, data, q)
        nle = pin.nonLinearEffects(model, data, q, dq)
        pin.forwardKinematics(model, data, q, dq, self._zeros)
        self._fill_positions()
        f = self._tool_frame
        dJdq = pin.getFrameClassicalAcceleration(model, data, f, _LWA).linear
        pin.computeJointJacobians(model, data)
        Jw = data.J  # (6, nv), world frame
        J = pin.getFrameJacobian(model, data, f, _LWA)[:3]  # (3, nv)
        JT = J.T

        pos = self._pos
        x = pos[-1].copy()  # the tool point is the chain's last point
        if self.x_desired is None:
            self.x_desired = x.copy()
        xd = self.x_desired if x_desired is None else x_desired

        # ---- danger subtask (eqs. 10, 17, 19)
        n_obs = pts.shape[0]
        if n_obs:
            # Chain point velocities: world twists of their bodies, v = v_O + ω × p.
            tw = ((Jw * dq) @ self._point_support_T).T  # (P, 6)
            vel = tw[:, :3] + np.einsum("ijk,pj,pk->pi", _EPS, tw[:, 3:], pos)
            a = pos[:-1]
            b = pos[1:]
            e = b - a
            # Closest point of every link to every obstacle point (or centre);
            # the link lengths are constant, so 1/|e|² is precomputed.
            t = np.einsum("nlk,lk->nl", pts[:, None, :] - a, e) * self._inv_len2
            np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)  # np.clip is slower
            closest = a + t[:, :, None] * e
            diff = pts[:, None, :] - closest
            dist2 = np.einsum("nlk,nlk->nl", diff, diff)
            kmin = dist2.argmin(axis=1)
            rows = self._rows(n_obs)
            dmin = np.sqrt(dist2[rows, kmin])
            if radii is None:
                field_pts = pts
                distance = dmin
            else:
                # Each sphere's point nearest the robot (on the robot if it touches).
                step = np.minimum(radii, dmin)
                if dmin.min() > 0.0:
                    scale = step / dmin
                else:
                    scale = np.divide(step, dmin, out=np.zeros(n_obs), where=dmin > 0)
                field_pts = pts - scale[:, None] * diff[rows, kmin]
                distance = dmin - step
            values, grads = _core.cumulative_field_gradient(
                field_pts, a, vel[:-1], b, vel[1:], self.k1, self.k2, self.gamma, self._w
            )
            if radii is not None and distance.min() <= 0.0:
                # A sphere reaches the robot: its nearest point is on the robot.
                touch = distance <= 0.0
                values[touch] = math.inf
                grads[touch] = 0.0
            gnorm = np.sqrt(np.einsum("nk,nk->n", grads, grads))
            if gnorm.min() > 0.0 and math.isfinite(values @ values):  # values >= 0
                dvec = grads * (values / gnorm)[:, None]
            else:  # on a link (+inf) or at a point of symmetry: no direction
                scale = np.divide(
                    values, gnorm, out=np.zeros(n_obs), where=(gnorm > 0) & np.isfinite(values)
                )
                dvec = grads * scale[:, None]
            th = self.thresholds
            if type(th) is float:
                m_raw = 1.0 if values.max() <= th else 0.0
            else:
                m_raw = 1.0 if bool((values <= th).all()) else 0.0
            if self.k_F > 0.0:
                F = self.k_F * dvec  # (N, 3), applied at each link's closest point
                # T = Σ_k (support of link k) ⊙ Jwᵀ [Σ_j F_j; Σ_j c_jk × F_j]
                # (wrenches about the world origin, world-frame Jacobian).
                mom = np.einsum("ijk,nlj,nk->li", _EPS, closest, F)  # (L, 3)
                tau_sub = ((self._ones(n_obs) @ F) @ Jw[:3]) * self._seg_count + np.einsum(
                    "lc,lc->c", mom @ Jw[3:], self._seg_support
                )
            else:
                tau_sub = self._zeros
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
        # T = b + g + m Jᵀ A (ẍ* − J̇q̇) + [(1 − m) I + m Nᵀ](T_subtask − D q̇)
        MiJt = Minv @ JT  # (n, 3)
        A = _inv3(J @ MiJt)
        Jbar = MiJt @ A
        err = xd - x
        xdd = self.kp * err - self.kd * (J @ dq)
        tau_x = JT @ (A @ (xdd - dJdq))  # Jᵀ(A ẍ* + h + p) − Jᵀ J̄ᵀ (b + g)
        d_dq = self.damping * (M @ dq)  # D q̇
        u = tau_sub - d_dq  # T_subtask − D q̇
        if m == 1.0:
            tau = nle + tau_x + (u - JT @ (u @ Jbar))
        elif m == 0.0:
            tau = nle + u
        else:
            tau = nle + m * (tau_x + (u - JT @ (u @ Jbar))) + (1.0 - m) * u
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
        self._last_parts = (nle.copy(), tau_x, d_dq, JT.copy(), Jbar)
        return tau

    @property
    def last_tau_task(self) -> NDArray[np.float64]:
        """T_task of the last call: Jᵀ(A ẍ* + h + p) + Nᵀ(b + g − D q̇), (n,)."""
        if self._last_parts is None:
            return np.zeros(self.nv)
        nle, tau_x, d_dq, JT, Jbar = self._last_parts
        # Jᵀ(h + p) + Nᵀ(b + g) = b + g, and tau_x = Jᵀ A (ẍ* − J̇q̇).
        return nle + tau_x - (d_dq - JT @ (d_dq @ Jbar))

    def _ones(self, n: int) -> NDArray[np.float64]:
        if self._ones_cache.shape[0] != n:
            self._ones_cache = np.ones(n)
        return self._ones_cache

    def _rows(self, n: int) -> NDArray[np.intp]:
        if self._rows_cache.shape[0] != n:
            self._rows_cache = np.arange(n)
        return self._rows_cache


def _inv3(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a 3 × 3 matrix by cofactors (half the cost of np.linalg.inv here).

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
            [A * r, (c * h - b * i) * r, (b * f - c * e) * r],
            [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
            [C * r, (b * g - a * h) * r, (a * e - b * d) * r],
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
