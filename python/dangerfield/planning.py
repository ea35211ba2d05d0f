"""Danger-aware motion planning on OMPL (the Open Motion Planning Library).

The paper closes with safety-aware planning as the next step. This module
plans joint-space paths whose cost is the integral of the exact cumulative
danger field at the obstacles, kinetic part included, with OMPL's optimal
planners (the ``ompl`` package, Python bindings of OMPL 2):

* :class:`DangerObjective`, an ``ompl.base.OptimizationObjective`` whose
  ``motionCost`` is the danger integral of a straight joint-space motion
  executed at the nominal joint speed, plus an optional path-length term;
  any OMPL planner takes it, and it combines with other objectives;
* :func:`plan`: joint limits from the model, a validity checker on the link
  capsules, a simplified, time-parametrised path with its danger profile,
  checked densely before it is returned;
* :data:`SCENES` and :func:`scene`: a human arm in front of a robot with a
  start and a goal on either side of it (``dangerfield plan``).

The danger of a state
---------------------
Each obstacle is represented by points on its axis (``samples`` of them,
evenly spaced from end to end; one for a point or a sphere; points that
coincide, such as the joints two capsules of an arm share, count once). The
danger of a robot state (q, q̇) at time t is the cumulative field (eqs. 9,
12) summed over those points, where each point is where the obstacle is at
time t (``Obstacles.moved(t)``) and the field is that of the robot's motion
*relative to the point*: every link end velocity minus the point's velocity,
as the controller sees it. A motion towards a person thus costs more than
the same motion away (the kinetic part, k2 (γ I2 + I3), grows with the
approach speed). The points lie inside the obstacles, so the danger of a
valid state (no contact) is finite.

The cost of a motion
--------------------
A motion from q₁ to q₂ is executed at the nominal joint speed ``speed``
(rad/s, the Euclidean norm of q̇): q̇ = speed (q₂ − q₁)/|q₂ − q₁|, duration
T = |q₂ − q₁|/speed. Its cost is ``∫₀ᵀ D(q(t), q̇, t₁ + t) dt +
length_weight |q₂ − q₁|`` with D the danger above, integrated by composite
Gauss–Legendre quadrature (``nodes`` nodes on each of ⌈|q₂ − q₁|/resolution⌉
panels); the field of all the motion's nodes goes to the core in one state
batch (:func:`dangerfield._core.cumulative_field_states`). t₁, the time the
motion starts, is where the danger depends on time (moving obstacles): during
the search a state q is taken as reached at |q − q_start|/speed, the earliest
time the nominal speed allows (OMPL's cost of a motion knows nothing of the
path to it); the returned path's profile and danger integral use the times at
which its states are actually reached.

Planning
--------
:func:`plan` checks its arguments (a ValueError naming the argument), seeds
OMPL's random numbers (``ompl.util.RNG.setSeed``), runs the planner for
``time_limit`` seconds or ``iterations`` iterations, whichever comes first,
simplifies the path with the same objective, parametrises it at the nominal
speed, and re-checks it at every ``check_step`` radians against joint limits
and contact at the time each state is reached. With an iteration budget that
is reached within the time limit, the same seed gives the same path (OMPL is
single-threaded here). A planner that finds no exact solution, or a path that
fails the re-check, raises :class:`NoSolutionError`: an invalid path is never
returned.

Units: radians, seconds, metres.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Optional, Tuple, Union

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import field as _field
from . import human as _human
from . import robots as _robots
from .obstacles import Obstacles, as_obstacles

__all__ = [
    "PLANNERS",
    "SCENES",
    "DangerObjective",
    "NoSolutionError",
    "PlanResult",
    "Scene",
    "compare",
    "plan",
    "scene",
    "space_information",
]

#: The planners :func:`plan` runs (OMPL's asymptotically optimal ones).
#: PRMstar is not among them: OMPL's PRM* looks for solutions on a second
#: thread while the first grows the roadmap, and the ompl bindings hold the
#: GIL in ``solve``, so that thread's calls of the Python objective and
#: validity checker deadlock at its join.
PLANNERS = ("RRTstar", "BITstar", "InformedRRTstar")

_F = NDArray[np.float64]

#: Quadrature of a motion's danger integral: panels of at most RESOLUTION
#: radians with NODES Gauss–Legendre nodes each. On motions of the scenes
#: that pass a few centimetres from the arm this is within 2e-7 of a dense
#: (8001-point Simpson) integral, at 20 nodes per radian.
RESOLUTION = 0.3
NODES = 6


class NoSolutionError(RuntimeError):
    """No valid path was found within the planner's budget."""


# ----------------------------------------------------------------------------
# arguments


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _non_negative(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def _count(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _robot(robot) -> _robots.Robot:
    return robot if isinstance(robot, _robots.Robot) else _robots.load(robot)


def _limits(robot: _robots.Robot):
    """The model's joint limits, (nq,) each, checked finite and ordered."""
    lo = np.asarray(robot.model.lowerPositionLimit, dtype=float)
    hi = np.asarray(robot.model.upperPositionLimit, dtype=float)
    if robot.nq != robot.nv:
        raise ValueError(
            f"robot {robot.name!r} has nq = {robot.nq} != nv = {robot.nv} (continuous or "
            "spherical joints); planning needs one coordinate per joint"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(
            f"robot {robot.name!r} needs finite joint limits lower < upper to plan in, got "
            f"lower {lo.tolist()} and upper {hi.tolist()}"
        )
    return lo, hi


# ----------------------------------------------------------------------------
# kinematics and danger of many states


class _Kinematics:
    """The chain points of a robot and their velocities for many states.

    One call of the Rust chain kinematics (``_core.ChainKinematics``, the
    forward kinematics the controller runs, rust/src/kinematics.rs) for all
    the states; checked against Pinocchio's at construction (the controller
    makes the same check).
    """

    def __init__(self, robot: _robots.Robot) -> None:
        self.radii = np.ascontiguousarray(robot.link_radii, dtype=float)
        self.core = _core.ChainKinematics(*robot.chain_description(), robot.nq, robot.nv)
        robot.check_chain_points(self.positions(np.array(robot.q_home, dtype=float)))

    def chains(self, Q: _F, dQ: _F):
        """Chain points (K, P, 3) and their velocities (K, P, 3) at (Q, dQ) (K, n)."""
        return self.core.motion(Q, dQ)

    def positions(self, q: _F) -> _F:
        """Chain points (P, 3) at q."""
        return self.core.positions(q)

    def distances(self, q: _F, rows: _F) -> float:
        """Least distance between the obstacles (rows (N, 13)) and the link capsules at q."""
        d = _core.link_distances(rows, self.positions(q), self.radii)
        return float(d.min()) if d.size else math.inf


def _danger_points(obstacles: Obstacles, samples: int):
    """Points on the obstacles' axes and their velocities, (M, 3) each (see the module doc)."""
    pts, vel = [], []
    for a, va, b, vb in zip(obstacles.a, obstacles.va, obstacles.b, obstacles.vb):
        s = np.zeros(1) if np.all(a == b) else np.linspace(0.0, 1.0, samples)
        pts.append(a + s[:, None] * (b - a))
        vel.append(va + s[:, None] * (vb - va))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    both = np.concatenate([np.concatenate(pts), np.concatenate(vel)], axis=1)
    _, first = np.unique(both, axis=0, return_index=True)
    both = both[np.sort(first)]
    return np.ascontiguousarray(both[:, :3]), np.ascontiguousarray(both[:, 3:])


class _Danger:
    """The danger of robot states at the obstacles (see the module doc)."""

    def __init__(self, robot, obstacles, *, k1, k2, gamma, weighting, samples) -> None:
        self.kin = _Kinematics(robot)
        self.obstacles = obstacles
        self.points, self.velocities = _danger_points(obstacles, samples)
        self.moving = bool(np.any(self.velocities != 0.0))
        self.params = dict(zip(("k1", "k2", "gamma"), _core.field_params(k1, k2, gamma, weighting)))
        self.params["weighting"] = weighting

    def segments(self, Q: _F, dQ: _F):
        pos, vel = self.kin.chains(Q, dQ)
        return pos[:, :-1], vel[:, :-1], pos[:, 1:], vel[:, 1:]

    def __call__(self, Q: _F, dQ: _F, t: _F, parts: bool = False):
        """The danger (K,) of the states (Q, dQ) (K, n) at the times t (K,); with
        ``parts``, (danger, static, kinetic)."""
        r_a, v_a, r_b, v_b = self.segments(Q, dQ)
        K, M = Q.shape[0], self.points.shape[0]
        if M == 0:
            zero = np.zeros(K)
            return (zero, zero, zero) if parts else zero
        if not self.moving:
            args = (self.points, r_a, v_a, r_b, v_b)
        else:
            # One state per (state, point): the links move relative to the point.
            at = self.points[None] + t[:, None, None] * self.velocities[None]  # (K, M, 3)
            u = self.velocities[None, :, None, :]
            rep = lambda x: np.repeat(x, M, axis=0)  # noqa: E731
            args = (
                at.reshape(K * M, 1, 3),
                rep(r_a),
                (v_a[:, None] - u).reshape(K * M, -1, 3),
                rep(r_b),
                (v_b[:, None] - u).reshape(K * M, -1, 3),
            )
        danger = _core.cumulative_field_states(*args, **self.params).reshape(K, M).sum(axis=1)
        if not parts:
            return danger
        s, k = _core.field_parts_states(*args, **self.params)
        return danger, s.reshape(K, M).sum(axis=1), k.reshape(K, M).sum(axis=1)


class _MotionIntegral:
    """∫₀ᵀ D(q(t), q̇, t₁ + t) dt over a straight motion at the nominal speed,
    by composite Gauss–Legendre quadrature, all nodes in one state batch."""

    def __init__(self, danger: _Danger, speed: float, resolution: float, nodes: int) -> None:
        self.danger, self.speed, self.resolution = danger, speed, resolution
        x, w = np.polynomial.legendre.leggauss(nodes)
        self.x, self.w = 0.5 * (x + 1.0), 0.5 * w

    def __call__(self, q1: _F, q2: _F, t1: float) -> float:
        step = q2 - q1
        length = float(np.linalg.norm(step))
        if length == 0.0:
            return 0.0
        panels = max(1, math.ceil(length / self.resolution))
        s = ((np.arange(panels)[:, None] + self.x[None]) / panels).ravel()
        w = np.tile(self.w, panels) / panels
        duration = length / self.speed
        Q = q1[None] + s[:, None] * step[None]
        dQ = np.broadcast_to(step * (self.speed / length), Q.shape)
        return duration * float(w @ self.danger(Q, dQ, t1 + s * duration))


# ----------------------------------------------------------------------------
# OMPL


def _q_of(state, n: int) -> _F:
    return np.array(state[0:n], dtype=float)


#: The joint-space step (rad) at which the planner checks motions for contact.
MOTION_STEP = 0.02


def space_information(
    robot,
    obstacles=None,
    *,
    speed: float = 1.0,
    clearance: float = 0.0,
    start: Optional[ArrayLike] = None,
    bounds: Optional[Tuple[ArrayLike, ArrayLike]] = None,
    motion_step: float = MOTION_STEP,
):
    """An ``ompl.base.SpaceInformation`` for a robot among obstacles.

    A real vector space bounded by the model's joint limits (or by
    ``bounds``, a (lower, upper) pair within them), whose states are valid
    when every link capsule (``robot.link_radii``) is more than ``clearance``
    metres from every obstacle, moving obstacles being taken where they are
    at |q − start|/speed (see the module doc). Motions are checked every
    ``motion_step`` radians.
    """
    robot = _robot(robot)
    obstacles = as_obstacles(obstacles)
    speed = _positive(speed, "speed")
    clearance = _non_negative(clearance, "clearance")
    motion_step = _positive(motion_step, "motion_step")
    lo, hi = _limits(robot)
    if bounds is not None:
        lo = np.maximum(lo, np.asarray(bounds[0], dtype=float))
        hi = np.minimum(hi, np.asarray(bounds[1], dtype=float))
        if lo.shape != (robot.nq,) or not np.all(lo < hi):
            raise ValueError(
                f"bounds must be a (lower, upper) pair of ({robot.nq},) arrays with lower < upper "
                "within the joint limits"
            )
    n = robot.nq
    space = ob.RealVectorStateSpace(n)
    box = ob.RealVectorBounds(n)
    for i in range(n):
        box.setLow(i, float(lo[i]))
        box.setHigh(i, float(hi[i]))
    space.setBounds(box)
    si = ob.SpaceInformation(space)
    checker = _Validity(robot, obstacles, speed=speed, clearance=clearance, start=start)
    si.setStateValidityChecker(lambda s: checker(_q_of(s, n)))
    si.setStateValidityCheckingResolution(motion_step / space.getMaximumExtent())
    si.setup()
    return si


class _Validity:
    """Joint limits and no contact (see :func:`space_information`)."""

    def __init__(self, robot, obstacles, *, speed, clearance, start) -> None:
        self.kin = _Kinematics(robot)
        self.lo, self.hi = _limits(robot)
        self.obstacles = obstacles
        self.rows = np.ascontiguousarray(obstacles.rows)
        self.moving = bool(np.any(obstacles.va != 0.0) or np.any(obstacles.vb != 0.0))
        self.speed, self.clearance = speed, clearance
        self.start = None if start is None else np.asarray(start, dtype=float)

    def rows_at(self, t: float) -> _F:
        return self.rows if not self.moving or t == 0.0 else self.obstacles.moved(t).rows

    def time_of(self, q: _F) -> float:
        if self.start is None or not self.moving:
            return 0.0
        return float(np.linalg.norm(q - self.start)) / self.speed

    def distance(self, q: _F, t: Optional[float] = None) -> float:
        if len(self.obstacles) == 0:
            return math.inf
        return self.kin.distances(q, self.rows_at(self.time_of(q) if t is None else t))

    def __call__(self, q: _F, t: Optional[float] = None) -> bool:
        if np.any(q < self.lo) or np.any(q > self.hi):
            return False
        return self.distance(q, t) > self.clearance


class DangerObjective(ob.OptimizationObjective):
    """The danger integral of a motion as an OMPL optimization objective.

    Parameters
    ----------
    robot : Robot or str
    obstacles : Obstacles or (N, 3) array_like
        Points, spheres, capsules (a human arm: :func:`dangerfield.human.arm`),
        each possibly moving.
    space_information : ompl.base.SpaceInformation, optional
        The space the planner searches; default :func:`space_information` of
        the robot and obstacles (with ``speed`` and ``start``).
    speed : float, default 1
        The nominal joint speed |q̇|, rad/s (> 0).
    k1, k2, gamma, weighting
        The field's parameters, as for :func:`dangerfield.cumulative_field`.
    length_weight : float, default 0
        Weight of the joint-space length term (cost units per radian, >= 0).
    start : (nq,) array_like, optional
        Where the path starts: the time origin for moving obstacles (see the
        module doc). :func:`plan` sets it.
    samples : int, default 3
        Points on each segment or capsule obstacle's axis (>= 2).
    resolution : float, default :data:`RESOLUTION`
        The largest joint-space length (rad) of a quadrature panel.
    nodes : int, default :data:`NODES`
        Gauss–Legendre nodes per panel.

    The cost of the motion between two states is :meth:`motion_cost`; a state
    costs nothing by itself. Costs add along a path and lower is better.
    """

    def __init__(
        self,
        robot,
        obstacles=None,
        *,
        space_information: Optional[ob.SpaceInformation] = None,
        speed: float = 1.0,
        k1: float = 1.0,
        k2: float = 1.0,
        gamma: float = 1.0,
        weighting: str = "parameter",
        length_weight: float = 0.0,
        start: Optional[ArrayLike] = None,
        samples: int = 3,
        resolution: float = RESOLUTION,
        nodes: int = NODES,
    ) -> None:
        robot = _robot(robot)
        obstacles = as_obstacles(obstacles)
        self.speed = _positive(speed, "speed")
        self.length_weight = _non_negative(length_weight, "length_weight")
        self.resolution = _positive(resolution, "resolution")
        self.nodes = _count(nodes, "nodes")
        self.samples = _count(samples, "samples", 2)
        self.n = robot.nq
        self.start = (
            None
            if start is None
            else _field._finite(_field._as_float_array(start, "start"), "start")
        )
        if self.start is not None and self.start.shape != (self.n,):
            raise ValueError(f"start must have shape ({self.n},), got {self.start.shape}")
        if space_information is None:
            space_information = globals()["space_information"](
                robot, obstacles, speed=self.speed, start=self.start
            )
        super().__init__(space_information)
        self._si = space_information
        self.robot, self.obstacles = robot, obstacles
        self.danger = _Danger(
            robot, obstacles, k1=k1, k2=k2, gamma=gamma, weighting=weighting, samples=self.samples
        )
        self._integral = _MotionIntegral(self.danger, self.speed, self.resolution, self.nodes)
        self.evaluations = 0

    # ---- the cost, from numpy

    def time_of(self, q: _F) -> float:
        """The time at which the search takes state q to be reached (see the module doc)."""
        if self.start is None or not self.danger.moving:
            return 0.0
        return float(np.linalg.norm(np.asarray(q, dtype=float) - self.start)) / self.speed

    def motion_cost(self, q1: ArrayLike, q2: ArrayLike, t1: Optional[float] = None) -> float:
        """The cost of the straight motion q1 → q2 started at time t1 (default
        :meth:`time_of` q1): its danger integral plus the length term."""
        q1 = np.asarray(q1, dtype=float)
        q2 = np.asarray(q2, dtype=float)
        return self.danger_integral(q1, q2, t1) + self.length_weight * float(
            np.linalg.norm(q2 - q1)
        )

    def danger_integral(self, q1: ArrayLike, q2: ArrayLike, t1: Optional[float] = None) -> float:
        """∫ D dt over the motion q1 → q2 at the nominal speed, from time t1
        (default :meth:`time_of` q1)."""
        q1 = np.asarray(q1, dtype=float)
        self.evaluations += 1
        return self._integral(
            q1, np.asarray(q2, dtype=float), self.time_of(q1) if t1 is None else t1
        )

    # ---- OMPL's interface

    def motionCost(self, s1, s2):  # noqa: N802 (OMPL's name)
        return ob.Cost(self.motion_cost(_q_of(s1, self.n), _q_of(s2, self.n)))

    def stateCost(self, s):  # noqa: N802
        return ob.Cost(0.0)

    def isSymmetric(self):  # noqa: N802
        # A motion towards an obstacle costs more than its reverse.
        return False

    def motionCostHeuristic(self, s1, s2):  # noqa: N802
        # Admissible: the danger integral is >= 0.
        return ob.Cost(self.length_weight * self._si.distance(s1, s2))


# ----------------------------------------------------------------------------
# the result


@dataclasses.dataclass
class PlanResult:
    """A planned path, time-parametrised at the nominal speed, with its danger.

    Attributes
    ----------
    planner, objective : str
        The planner's name and ``"danger"`` or ``"length"`` (or the given
        objective's description).
    seed : int
    planning_time : float
        Wall-clock seconds in the planner (simplification included).
    iterations : int
        Planner iterations run.
    vertices : (S, n) ndarray
        The simplified path's vertices, start to goal.
    t, q, dq : (M,), (M, n), (M, n) ndarrays
        The path sampled every ``check_step`` radians or less (and at every
        vertex): time, joint positions, joint velocities (|dq| = speed; the
        velocity of the motion that leaves each sample, zero at the goal).
    danger, static, kinetic : (M,) ndarrays
        The danger at the obstacles at each sample and its static and kinetic
        parts (module doc), at the obstacles' positions at time t.
    distance : (M,) ndarray
        The least distance between the obstacles and the link capsules, metres.
    length : float
        Joint-space length, radians.
    peak_danger, integrated_danger : float
        The largest danger along the path and its time integral (the danger
        term of :class:`DangerObjective`'s cost, with the actual times).
    speed : float
    """

    planner: str
    objective: str
    seed: int
    planning_time: float
    iterations: int
    vertices: _F
    t: _F
    q: _F
    dq: _F
    danger: _F
    static: _F
    kinetic: _F
    distance: _F
    length: float
    peak_danger: float
    integrated_danger: float
    speed: float

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def _timed(vertices: _F, speed: float, step: float):
    """Samples of a polyline at most ``step`` apart (vertices included), their
    times at the nominal speed, and their joint velocities."""
    seg = np.diff(vertices, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    keep = lengths > 0
    vertices = np.concatenate([vertices[:1], vertices[1:][keep]])
    seg, lengths = seg[keep], lengths[keep]
    n = vertices.shape[1]
    if len(lengths) == 0:
        return vertices[:1], np.zeros(1), np.zeros((1, n)), vertices, np.zeros(1)
    t_vertex = np.concatenate([[0.0], np.cumsum(lengths) / speed])
    q, t, dq = [], [], []
    for i, (d, L) in enumerate(zip(seg, lengths)):
        m = max(1, math.ceil(L / step))
        s = np.arange(m) / m
        q.append(vertices[i] + s[:, None] * d)
        t.append(t_vertex[i] + s * (L / speed))
        dq.append(np.broadcast_to(d * (speed / L), (m, n)))
    q.append(vertices[-1:])
    t.append(t_vertex[-1:])
    dq.append(np.zeros((1, n)))
    return np.concatenate(q), np.concatenate(t), np.concatenate(dq), vertices, t_vertex


# ----------------------------------------------------------------------------
# plan


def _state(space, q: _F):
    s = space.allocState()
    for i, x in enumerate(q):
        s[i] = float(x)
    return s


def _seed(seed: int) -> None:
    # OMPL reports an error when the seed is set after its first random
    # number; the seed generator is reset all the same, so that a plan's
    # random numbers depend on its seed alone (checked by the tests).
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(seed)
    finally:
        ou.setLogLevel(level)


#: The RRT* planners' largest extension (rad) unless given, and the largest
#: radius of their neighbourhoods: OMPL's k-nearest rule takes about 450 log n
#: neighbours in 6 dimensions (the whole tree for a long time), each a motion
#: whose danger integral is evaluated, where a radius takes those within it.
PLANNER_RANGE = 1.0


def _planner(name: str, si, range_: Optional[float]):
    p = getattr(og, name)(si)
    if hasattr(p, "setRange"):
        p.setRange(PLANNER_RANGE if range_ is None else range_)
        p.setKNearest(False)
    return p


def plan(
    robot,
    q_start: ArrayLike,
    q_goal: ArrayLike,
    obstacles=None,
    *,
    planner: str = "RRTstar",
    time_limit: float = 10.0,
    iterations: Optional[int] = None,
    seed: int = 1,
    objective: Union[str, ob.OptimizationObjective] = "danger",
    speed: float = 1.0,
    k1: float = 1.0,
    k2: float = 1.0,
    gamma: float = 1.0,
    weighting: str = "parameter",
    length_weight: float = 0.0,
    clearance: float = 0.0,
    planner_range: Optional[float] = None,
    check_step: float = 0.005,
    search_margin: Optional[float] = 0.5,
    simplify: bool = True,
    progress: Optional[Callable[[float, int], None]] = None,
) -> PlanResult:
    """Plan a path from q_start to q_goal among obstacles.

    Parameters
    ----------
    robot : Robot or str
    q_start, q_goal : (nq,) array_like
        Within the joint limits and not in contact.
    obstacles : Obstacles or (N, 3) array_like, optional
    planner : {"RRTstar", "BITstar", "InformedRRTstar"}
        (``"PRMstar"``: a ValueError, see :data:`PLANNERS`)
    time_limit : float, default 10
        Seconds (> 0) for the planner.
    iterations : int, optional
        Stop after this many planner iterations (if the time limit has not
        come first): with it, the same seed gives the same path.
    seed : int, default 1
        OMPL's random seed (>= 1).
    objective : "danger", "length" or ompl.base.OptimizationObjective
        ``"danger"``: :class:`DangerObjective` with the field parameters,
        ``speed`` and ``length_weight`` given here; ``"length"``: OMPL's
        path length (the length-optimal baseline); or an objective built on
        a :func:`space_information` of this robot.
    speed : float, default 1
        The nominal joint speed, rad/s (> 0): the path's timing, and the
        velocities of the danger.
    k1, k2, gamma, weighting
        The field's parameters (the danger profile, and the "danger"
        objective).
    length_weight : float, default 0
    clearance : float, default 0
        The least distance (m) a valid state keeps between the link capsules
        and the obstacles.
    planner_range : float, optional
        The RRT* planners' largest extension (rad; OMPL's "range"), also the
        radius of their neighbourhoods; default :data:`PLANNER_RANGE`.
    check_step : float, default 0.005
        Joint-space step (rad) of the dense re-check and of the samples.
    search_margin : float or None, default 0.5
        The planner samples the box that holds q_start and q_goal widened by
        this many radians on every joint (within the joint limits), or, with
        None, the whole joint range. Far from the start and the goal lie only
        long detours, and the box keeps the samples dense where paths go.
    simplify : bool, default True
        Shortcut and smooth the path with the objective.
    progress : callable, optional
        Called as ``progress(elapsed_seconds, iterations)`` while planning.

    Returns
    -------
    PlanResult

    Raises
    ------
    ValueError
        A start or goal outside the joint limits or in contact, an unknown
        planner, a non-positive time limit or speed, any other bad argument
        (the message names it).
    NoSolutionError
        No exact solution within the budget, or none that passes the dense
        re-check.
    """
    robot = _robot(robot)
    obstacles = as_obstacles(obstacles)
    if planner == "PRMstar":
        raise ValueError(
            "planner 'PRMstar' is not available: OMPL's PRM* checks for solutions on a second "
            "thread, whose calls of the Python objective deadlock in the ompl bindings; use "
            + ", ".join(PLANNERS)
        )
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    time_limit = _positive(time_limit, "time_limit")
    speed = _positive(speed, "speed")
    clearance = _non_negative(clearance, "clearance")
    check_step = _positive(check_step, "check_step")
    if iterations is not None:
        iterations = _count(iterations, "iterations")
    seed = _count(seed, "seed")
    if planner_range is not None:
        planner_range = _positive(planner_range, "planner_range")
    lo, hi = _limits(robot)
    n = robot.nq
    qs, qg = (
        _endpoint(q, name, n, lo, hi) for q, name in ((q_start, "q_start"), (q_goal, "q_goal"))
    )

    if isinstance(objective, str):
        if objective not in ("danger", "length"):
            raise ValueError(
                "objective must be 'danger', 'length' or an ompl.base.OptimizationObjective, "
                f"got {objective!r}"
            )
        box = None
        if search_margin is not None:
            m = _positive(search_margin, "search_margin")
            box = (np.minimum(qs, qg) - m, np.maximum(qs, qg) + m)
        si = space_information(
            robot, obstacles, speed=speed, clearance=clearance, start=qs, bounds=box
        )
        name = objective
        obj = (
            DangerObjective(
                robot,
                obstacles,
                space_information=si,
                speed=speed,
                k1=k1,
                k2=k2,
                gamma=gamma,
                weighting=weighting,
                length_weight=length_weight,
                start=qs,
            )
            if objective == "danger"
            else ob.PathLengthOptimizationObjective(si)
        )
    elif isinstance(objective, ob.OptimizationObjective):
        obj, si = objective, objective.getSpaceInformation()
        if si.getStateDimension() != n:
            raise ValueError(
                f"objective plans in {si.getStateDimension()} dimensions, robot "
                f"{robot.name!r} has {n} joints"
            )
        name = obj.getDescription()
    else:
        raise ValueError(
            "objective must be 'danger', 'length' or an ompl.base.OptimizationObjective, "
            f"got {type(objective).__name__}"
        )
    validity = _Validity(robot, obstacles, speed=speed, clearance=clearance, start=qs)
    for q, label, t in ((qs, "q_start", 0.0), (qg, "q_goal", None)):
        d = validity.distance(q, t)
        if not d > clearance:
            raise ValueError(
                f"{label} is in contact with the obstacles (least distance between the link "
                f"capsules and the obstacles {d:.4g} m, clearance {clearance:g} m)"
            )
    if isinstance(obj, DangerObjective):
        integrate = _MotionIntegral(obj.danger, speed, obj.resolution, obj.nodes)
    else:
        danger = _Danger(
            robot, obstacles, k1=k1, k2=k2, gamma=gamma, weighting=weighting, samples=3
        )
        integrate = _MotionIntegral(danger, speed, RESOLUTION, NODES)

    _seed(seed)
    space = si.getStateSpace()
    ss = og.SimpleSetup(si)
    ss.setStartAndGoalStates(_state(space, qs), _state(space, qg))
    ss.setOptimizationObjective(obj)
    ss.setPlanner(_planner(planner, si, planner_range))
    count = [0]
    t0 = time.perf_counter()
    last = [t0]

    def stop() -> bool:
        count[0] += 1
        now = time.perf_counter()
        if progress is not None and now - last[0] > 0.1:
            last[0] = now
            progress(now - t0, count[0])
        return now - t0 >= time_limit or (iterations is not None and count[0] > iterations)

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_ERROR)
    try:
        status = ss.solve(ob.PlannerTerminationCondition(stop))
        if not ss.haveExactSolutionPath():
            raise NoSolutionError(
                f"{planner} found no path from q_start to q_goal within {time_limit:g} s"
                + (f" / {iterations} iterations" if iterations is not None else "")
                + f" (OMPL: {status.asString()})"
            )
        path = ss.getSolutionPath()
        raw = np.array([_q_of(path.getState(i), n) for i in range(path.getStateCount())])
        vertices = _shorten(raw, si, obj) if simplify else raw
    finally:
        ou.setLogLevel(level)
    planning_time = time.perf_counter() - t0
    if progress is not None:
        progress(planning_time, count[0])
    for candidate in (vertices, raw) if simplify else (raw,):
        result = _profile(candidate, validity, integrate, check_step)
        if result is not None:
            break
    else:
        raise NoSolutionError(
            f"{planner}'s path from q_start to q_goal failed the dense re-check every "
            f"{check_step:g} rad (contact or joint limits between the checked states)"
        )
    return PlanResult(
        planner=planner,
        objective=name,
        seed=seed,
        planning_time=planning_time,
        iterations=min(count[0], iterations) if iterations is not None else count[0],
        speed=speed,
        **result,
    )


def _shorten(vertices: _F, si, obj, rounds: int = 20) -> _F:
    """The path with shortcuts and smoothing that lower the objective's cost.

    Deterministic (OMPL's own simplifier draws random shortcuts, and removes
    vertices whatever they cost): a vertex goes when the direct motion
    between its neighbours is valid and cheaper than the two it replaces,
    and then each interior vertex moves a quarter of the way towards the
    midpoint of its neighbours when that is valid and cheaper, for at most
    ``rounds`` rounds or until nothing changes.
    """
    space = si.getStateSpace()
    states = {}

    def state(q):
        key = q.tobytes()
        if key not in states:
            states[key] = _state(space, q)
        return states[key]

    costs = {}

    def cost(a, b):
        key = a.tobytes() + b.tobytes()
        if key not in costs:
            costs[key] = obj.motionCost(state(a), state(b)).value()
        return costs[key]

    def valid(a, b):
        return si.checkMotion(state(a), state(b))

    v = [np.array(q) for q in vertices]
    for _ in range(rounds):
        changed = False
        i = 1
        while i < len(v) - 1:
            if cost(v[i - 1], v[i + 1]) < cost(v[i - 1], v[i]) + cost(v[i], v[i + 1]) and valid(
                v[i - 1], v[i + 1]
            ):
                del v[i]
                changed = True
            else:
                i += 1
        for i in range(1, len(v) - 1):
            moved = 0.75 * v[i] + 0.125 * (v[i - 1] + v[i + 1])
            before = cost(v[i - 1], v[i]) + cost(v[i], v[i + 1])
            after = cost(v[i - 1], moved) + cost(moved, v[i + 1])
            if (
                after < before
                and si.isValid(state(moved))
                and valid(v[i - 1], moved)
                and valid(moved, v[i + 1])
            ):
                v[i] = moved
                changed = True
        if not changed:
            break
    return np.array(v)


def _endpoint(q, name: str, n: int, lo: _F, hi: _F) -> _F:
    arr = _field._finite(_field._as_float_array(q, name), name)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    bad = np.flatnonzero((arr < lo) | (arr > hi))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} is outside the joint limits: joint {i + 1} is {float(arr[i])!r}, limits "
            f"[{float(lo[i])!r}, {float(hi[i])!r}]"
        )
    return arr.copy()


def _profile(vertices, validity: _Validity, integrate: _MotionIntegral, check_step):
    """The timed samples of a path and their danger, or None if a sample is not valid."""
    danger = integrate.danger
    q, t, dq, vertices, t_vertex = _timed(vertices, integrate.speed, check_step)
    inside = np.all((q >= validity.lo) & (q <= validity.hi), axis=1)
    if not inside.all():
        return None
    distance = np.array([validity.distance(qk, tk) for qk, tk in zip(q, t)])
    if not np.all(distance > validity.clearance):
        return None
    d, s, k = danger(q, dq, t, parts=True)
    integral = sum(
        integrate(vertices[i], vertices[i + 1], t_vertex[i]) for i in range(len(vertices) - 1)
    )
    length = float(np.sum(np.linalg.norm(np.diff(vertices, axis=0), axis=1)))
    return dict(
        vertices=vertices,
        t=t,
        q=q,
        dq=dq,
        danger=d,
        static=s,
        kinetic=k,
        distance=distance,
        length=length,
        peak_danger=float(d.max()),
        integrated_danger=integral,
    )


# ----------------------------------------------------------------------------
# scenes


@dataclasses.dataclass(frozen=True)
class Scene:
    """A planning problem: a robot's start and goal among obstacles."""

    name: str
    robot: str
    q_start: tuple
    q_goal: tuple
    obstacles: Obstacles
    description: str


def _arm_in_front(robot: _robots.Robot, q_mid, *, gap: float, height: float) -> Obstacles:
    """A person's arm reaching towards the robot, its hand ``gap`` metres beyond
    (< 0: short of) the tool point at ``q_mid`` (horizontally, away from the base) and
    ``height`` above it; the forearm and upper arm rise away from the robot."""
    tip = robot.tool_point(np.asarray(q_mid, float))
    out = np.array([tip[0], tip[1], 0.0])
    out /= np.linalg.norm(out)
    up = np.array([0.0, 0.0, 1.0])
    hand = tip + gap * out + height * up
    wrist = hand + 0.09 * out
    elbow = wrist + 0.25 * out + 0.04 * up
    shoulder = elbow + 0.22 * out + 0.18 * up
    return _human.arm(shoulder, elbow, wrist, hand)


SCENES = ("arm",)


def scene(robot, name: str = "arm") -> Scene:
    """A built-in scene for a robot (tuned for ``"puma560"`` and ``"panda"``).

    ``"arm"``: a person stands in front of the robot and reaches towards it,
    the hand 3 cm inside the tool point's path between a start and a goal on
    either side of the arm (the robot's base turning by about 100°): the
    straight joint-space motion would hit the hand, and the shortest path
    grazes it. For another
    robot the start and goal are its home posture with the first joint
    turned by ∓0.9 rad.
    """
    robot = _robot(robot)
    if name not in SCENES:
        raise ValueError(f"scene must be one of {', '.join(SCENES)}, got {name!r}")
    key = robot.name
    if key in _ARM_SCENES:
        q0, q1, gap, height = _ARM_SCENES[key]
    else:
        # Any other robot: its home posture with the first joint turned either way.
        lo, hi = _limits(robot)
        turn = np.zeros(robot.nq)
        turn[0] = 0.9
        q0 = np.clip(robot.q_home - turn, lo, hi)
        q1 = np.clip(robot.q_home + turn, lo, hi)
        gap, height = -0.03, 0.0
    q_mid = 0.5 * (np.asarray(q0) + np.asarray(q1))
    return Scene(
        name=name,
        robot=key,
        q_start=tuple(q0),
        q_goal=tuple(q1),
        obstacles=_arm_in_front(robot, q_mid, gap=gap, height=height),
        description="a person's arm reaching in front of the robot, start and goal on either "
        "side of it",
    )


# q_start, q_goal; the hand's gap beyond the middle tool point and its height (m).
_ARM_SCENES = {
    "puma560": (
        (-0.9, 0.785, -3.1, 0.0, 0.785, 0.0),
        (0.9, 0.785, -3.1, 0.0, 0.785, 0.0),
        -0.03,
        0.0,
    ),
    "panda": (
        (-0.9, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785),
        (0.9, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785),
        -0.03,
        0.0,
    ),
}


# ----------------------------------------------------------------------------
# the danger-aware path beside the length-optimal one


def compare(
    robot,
    q_start: ArrayLike,
    q_goal: ArrayLike,
    obstacles=None,
    *,
    progress: Optional[Callable[[str, float, int], None]] = None,
    **kwargs,
):
    """The danger-aware path and the length-optimal baseline from the same
    planner, seed and budget: ``(danger_result, baseline_result, summary)``,
    ``summary`` holding the keys ``dangerfield plan`` writes."""
    robot = _robot(robot)
    runs = {}
    for which in ("danger", "length"):
        cb = None if progress is None else (lambda t, i, w=which: progress(w, t, i))
        runs[which] = plan(
            robot, q_start, q_goal, obstacles, objective=which, progress=cb, **kwargs
        )
    d, b = runs["danger"], runs["length"]
    summary = {
        "robot": robot.name,
        "planner": d.planner,
        "seed": d.seed,
        "planning_time": d.planning_time,
        "iterations": d.iterations,
        "speed": d.speed,
        "length": d.length,
        "peak_danger": d.peak_danger,
        "integrated_danger": d.integrated_danger,
        "duration": d.duration,
        "min_distance": float(d.distance.min()),
        "length_baseline": b.length,
        "peak_danger_baseline": b.peak_danger,
        "integrated_danger_baseline": b.integrated_danger,
        "planning_time_baseline": b.planning_time,
        "min_distance_baseline": float(b.distance.min()),
    }
    return d, b, summary


# ----------------------------------------------------------------------------
# files


def path_columns(n: int) -> list:
    """The header of ``path.csv``: t, q1…qn, dq1…dqn, danger, then its static and
    kinetic parts and the least distance to the obstacles (m)."""
    return (
        ["t"]
        + [f"q{i}" for i in range(1, n + 1)]
        + [f"dq{i}" for i in range(1, n + 1)]
        + ["danger", "static", "kinetic", "distance"]
    )


def _write_path(path, res: PlanResult) -> None:
    table = np.column_stack(
        [res.t, res.q, res.dq, res.danger, res.static, res.kinetic, res.distance]
    )
    # 17 significant digits: every number reads back exactly.
    np.savetxt(
        path,
        table,
        fmt="%.17g",
        delimiter=",",
        header=",".join(path_columns(res.q.shape[1])),
        comments="",
    )


#: The files :func:`write_outputs` writes.
OUTPUTS = ("summary.json", "path.csv", "path_baseline.csv", "danger.png", "snapshots.png")


def write_outputs(
    result: PlanResult, baseline: PlanResult, summary: dict, robot, obstacles, out_dir
):
    """Write ``summary.json``, ``path.csv`` (the danger-aware path),
    ``path_baseline.csv`` and the figures ``danger.png`` and ``snapshots.png``
    into ``out_dir``, as a set, atomically (:func:`dangerfield.report.write_set`).
    Returns the written paths by name."""
    import json

    from . import planning_figures, report

    robot = _robot(robot)
    obstacles = as_obstacles(obstacles)

    def fill(tmp):
        with open(tmp / "summary.json", "w") as fh:
            json.dump(summary, fh, indent=2, allow_nan=False)
            fh.write("\n")
        _write_path(tmp / "path.csv", result)
        _write_path(tmp / "path_baseline.csv", baseline)
        for name, fig in (
            ("danger", planning_figures.danger(result, baseline)),
            ("snapshots", planning_figures.snapshots(result, baseline, robot, obstacles)),
        ):
            fig.savefig(tmp / f"{name}.png", dpi=fig.dpi)
        return {name.split(".")[0]: name for name in OUTPUTS}

    return report.write_set(out_dir, fill)


def run(
    robot,
    out_dir,
    *,
    scene_name: str = "arm",
    progress: bool = True,
    **kwargs,
):
    """``dangerfield plan``: plan a scene both ways (:func:`compare`) and write
    the outputs (:func:`write_outputs`). ``kwargs`` go to :func:`plan`.
    Returns ``(result, baseline, summary, paths)``."""
    from tqdm.auto import tqdm

    robot = _robot(robot)
    sc = scene(robot, scene_name)
    iterations = kwargs.get("iterations")
    budget = float(iterations) if iterations is not None else float(kwargs.get("time_limit", 10.0))
    unit = "it" if iterations is not None else "s"
    with tqdm(
        total=2 * budget,
        unit=unit,
        disable=not progress,
        desc=f"planning {robot.name}",
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} " + unit + " [{elapsed}]",
    ) as bar:
        done = {"danger": 0.0, "length": 0.0}

        def update(which, elapsed, count):
            done[which] = min(budget, float(count if iterations is not None else elapsed))
            bar.n = done["danger"] + done["length"]
            bar.set_postfix_str(f"{which} path")
            bar.refresh()

        result, baseline, summary = compare(
            robot, sc.q_start, sc.q_goal, sc.obstacles, progress=update, **kwargs
        )
    summary = {"scene": sc.name, **summary}
    paths = write_outputs(result, baseline, summary, robot, sc.obstacles, out_dir)
    return result, baseline, summary, paths
