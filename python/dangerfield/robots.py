"""Robots as chains of moving line segments, on Pinocchio.

Section III-A of Lacevic & Rocco (IROS 2010) approximates a manipulator by the
polyline through its joints: each link is a segment whose endpoints' positions
and linear velocities come from direct kinematics. :class:`Robot` computes that
polyline from a :class:`pinocchio.Model` and feeds it to the closed-form field
of :mod:`dangerfield.field`; it also gives the closest point of every link to
every obstacle and the Jacobian of that material point, the ``J(q, j, k)`` of
eq. (19).

As in Pinocchio, the model (what the robot is) is separate from the data (the
per-call workspace): a :class:`Robot` owns one ``pinocchio.Data`` and a few
preallocated buffers and reuses them on every call, so use one ``Robot`` per
thread or controller. Returned arrays are always fresh (never views of the
workspace).

Built-in robots (:func:`load`)
------------------------------
``"puma560"``
    The paper's 6-DOF arm (Section VI): the Robotics Toolbox Puma 560
    (``rtb.models.DH.Puma560()``, including its 0.672 m pedestal), standard DH
    parameters, Corke & Armstrong-Helouvry's link masses, centres of mass and
    inertias, and the motor inertias as armature ``Jm·G²``; no friction. Frames
    ``"link0"`` (base) to ``"link6"`` are the DH frames. Tip frame ``"link6"``,
    whose origin is the wrist centre; default tool offset ``(0, 0, 0.2)`` m
    along z6, so that holding the tool point still leaves a null-space motion
    that moves a link (at the wrist centre it would not). ``q_home`` is the
    toolbox's nominal non-singular pose ``qn = (0, 45°, -180°, 0, 45°, 0)``.
``"panda"``
    Franka Emika Panda from example-robot-data's ``panda.urdf``, finger joints
    locked (7 DOF). Tip frame ``"panda_hand"`` (on the flange), default tool
    offset ``(0, 0, 0.1034)`` m, which puts the tool point at the fingertip
    centre (the URDF's ``panda_hand_tcp``). ``q_home`` is the SRDF's
    ``default`` pose ``(0, -π/4, 0, -3π/4, 0, π/2, π/4)``.
``"ur5"``
    Universal Robots UR5 from example-robot-data's ``ur5_robot.urdf``
    (6 DOF). Tip frame ``"tool0"``, zero tool offset.
    ``q_home = (0, -π/2, π/2, -π/2, -π/2, 0)``.

The segments
------------
The chain is the path of joints from the universe to the tip frame's parent
joint (``model.supports``), so branched models work: joints off that path
move no segment. Its points are the universe origin (the base), the origin of
every joint on the path, and the tool point (tip frame origin + tool offset,
the offset expressed in the tip frame). Consecutive points that coincide
(closer than 1e-9 m; for these joints the distance between consecutive
points does not depend on q) are merged at construction, so the number of
segments ``L`` is fixed and no segment has zero length. Segment ``k`` is
rigidly attached to the body of joint ``segment_joints[k]`` (0, the
universe, for a segment fixed to the base). Only joints whose origin is fixed
in their parent body (revolute, spherical, universal) may lie on the path.
Units: metres, metres per second, radians.

Link radii
----------
Each segment is also a capsule, the segment with a radius
(:attr:`Robot.link_radii`), for contact and distances between the robot and
obstacles (:meth:`Robot.distances`); never for the field, which is the
paper's, of the segments themselves. The Puma 560's are documented defaults
from its housings (pedestal 0.10 m, upper arm 0.09, shoulder offset 0.08,
forearm 0.06, wrist 0.05, tool 0.04). A URDF's, the Panda's and the UR5's
included, come from its collision geometry (:func:`collision_radii`): the
smallest capsule around each segment that contains the geometry of the
bodies carrying it (Panda 0.10–0.16 m, UR5 0.04–0.18 m, conservative
because the housings sit off the joint-to-joint line); 0 without collision
geometry. ``Robot(model, link_radii=...)`` sets them by hand (an (L,)
array, a scalar, or a dict of joint names).
"""

from __future__ import annotations

import importlib.metadata
import math
import os
from pathlib import Path
from typing import Optional, Tuple, Union

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import field as _field

__all__ = ["KNOWN_ROBOTS", "Robot", "collision_radii", "load"]

#: Names accepted by :func:`load` besides URDF paths.
KNOWN_ROBOTS = ("puma560", "panda", "ur5")

#: Consecutive chain points closer than this (metres) are merged.
MERGE_TOLERANCE = 1e-9

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# Joint types whose origin stays fixed in the parent body, so that a segment
# between two joint origins is rigidly attached to one body.
_FIXED_ORIGIN_JOINTS = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
    "JointModelSpherical",
    "JointModelSphericalZYX",
    "JointModelUniversal",
)

# One-axis joints with a motion subspace constant in the joint frame: the
# joints rust/src/dynamics.rs models (Robot.rigid_bodies).
_ONE_AXIS_JOINTS = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
)


# --------------------------------------------------------------------------
# argument checking


def _real_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    return _field._finite(_field._as_float_array(value, name), name)


def _vector(value: ArrayLike, name: str, n: int) -> NDArray[np.float64]:
    arr = _real_array(value, name)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


_points = _field._points


# --------------------------------------------------------------------------
# the robot


class Robot:
    """A manipulator seen as a chain of moving line segments (Section III-A).

    Parameters
    ----------
    model : pinocchio.Model
        The robot. Kept as is (not copied); do not change it afterwards.
    tip_frame : str or int, optional
        Name or id of the frame that carries the tool. Default: the last frame
        attached to the deepest joint of the model (for a serial URDF, its last
        link).
    tool_offset : (3,) array_like, optional
        The tool point in the tip frame, metres. Default zeros.
    name : str, optional
        Default ``model.name``.
    q_home : (nq,) array_like, optional
        A default configuration. Default ``pinocchio.neutral(model)``, which
        may be singular.
    link_radii : float, (L,) array_like or dict, optional
        The radius of each segment's capsule, metres (default 0), or a dict
        from joint names to the radius of the segments their bodies carry
        (others 0): used for
        contact and distances (:meth:`distances`), never for the field, which
        is the paper's, of the segments themselves. :func:`load` sets them
        (see "Link radii" in the module docstring).

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The model and its workspace, reused by every call.
    name : str
    nq, nv : int
    tip_frame : int
        Frame id of the tip frame (``tip_frame_name`` is its name).
    tool_offset : (3,) ndarray
        Tool point in the tip frame.
    q_home : (nq,) ndarray
    n_segments : int
        ``L``, the number of segments (fixed for a robot).
    segment_joints : (L,) ndarray of int
        Joint whose body carries each segment (0: fixed to the base).
    chain_points : tuple of (int, (3,) ndarray)
        The L + 1 chain points as (joint id, offset in that joint's frame);
        see :attr:`chain_points`.
    link_radii : (L,) ndarray
        The segments' capsule radii, metres.
    point_support, segment_support : (L+1, nv), (L, nv) ndarrays
        1 where a dof moves a chain point / a segment, else 0.
    """

    def __init__(
        self,
        model: pin.Model,
        tip_frame: Union[str, int, None] = None,
        *,
        tool_offset: Optional[ArrayLike] = None,
        name: Optional[str] = None,
        q_home: Optional[ArrayLike] = None,
        link_radii: Optional[ArrayLike] = None,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise TypeError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        self.model = model
        self.data = model.createData()
        self.name = str(name) if name is not None else str(model.name)
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.tip_frame = _frame_id(model, tip_frame)
        self.tip_frame_name = str(model.frames[self.tip_frame].name)
        self.tool_offset = (
            np.zeros(3) if tool_offset is None else _vector(tool_offset, "tool_offset", 3).copy()
        )
        if q_home is None:
            self.q_home = pin.neutral(model).copy()
        else:
            self.q_home = _vector(q_home, "q_home", self.nq).copy()
        self.q_home.setflags(write=False)
        self.tool_offset.setflags(write=False)

        frame = model.frames[self.tip_frame]
        self._tip_joint = int(frame.parentJoint)
        # The tool point in its joint's frame.
        self._tool_local = np.array(frame.placement.act(self.tool_offset), dtype=float)

        chain = [int(j) for j in model.supports[self._tip_joint]][1:]
        for j in chain:
            kind = model.joints[j].shortname()
            if kind not in _FIXED_ORIGIN_JOINTS:
                raise ValueError(
                    f"joint {model.names[j]!r} ({kind}) moves its origin relative to its "
                    "parent body; a Robot's chain may hold only revolute, spherical and "
                    "universal joints"
                )

        # Chain points: (joint, local offset), each fixed in the body of its
        # joint, and the distance to the previous point (constant in q).
        full = [(0, np.zeros(3), math.inf)]
        for j in chain:
            step = float(np.linalg.norm(model.jointPlacements[j].translation))
            full.append((j, np.zeros(3), step))
        full.append((self._tip_joint, self._tool_local, float(np.linalg.norm(self._tool_local))))

        kept = [0]
        for i in range(1, len(full)):
            if full[i][2] >= MERGE_TOLERANCE:
                kept.append(i)
        # If the tool point merges, the last kept point coincides with it.
        self._point_joints = [full[i][0] for i in kept]
        self._point_local = np.array([full[i][1] for i in kept], dtype=float).reshape(-1, 3)
        self._point_is_origin = [not np.any(full[i][1]) for i in kept]
        offsets = [self._point_local[i].copy() for i in range(len(kept))]
        for o in offsets:
            o.setflags(write=False)
        self._chain_points = tuple(zip(self._point_joints, offsets))
        self.segment_joints = np.array([full[i - 1][0] for i in kept[1:]], dtype=np.intp)
        self.segment_joints.setflags(write=False)
        self.n_segments = len(self.segment_joints)
        if isinstance(link_radii, dict):
            unknown = [name for name in link_radii if not model.existJointName(name)]
            if unknown:
                raise ValueError(f"link_radii names unknown joints: {unknown}")
            link_radii = [
                link_radii.get(str(model.names[int(j)]), 0.0) for j in self.segment_joints
            ]
        self.link_radii = _link_radii(link_radii, self.n_segments)

        # Which dofs move each chain point and each segment: (P, nv) and (L, nv).
        support = np.zeros((model.njoints, self.nv))
        for j in range(1, model.njoints):
            for s in model.supports[j][1:]:
                jm = model.joints[s]
                support[j, jm.idx_v : jm.idx_v + jm.nv] = 1.0
        self.point_support = np.ascontiguousarray(support[self._point_joints])
        self.segment_support = np.ascontiguousarray(support[np.asarray(self.segment_joints)])
        for a in (self.point_support, self.segment_support):
            a.setflags(write=False)

        # Workspace.
        n_points = len(kept)
        self._pos = np.zeros((n_points, 3))
        self._rigid_bodies = False  # not built yet (rigid_bodies)
        self._vel = np.zeros((n_points, 3))
        self._origins = np.zeros((self.n_segments, 3))
        self._jv = np.zeros((self.n_segments, 3, self.nv))
        self._jw = np.zeros((self.n_segments, 3, self.nv))

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, tip_frame={self.tip_frame_name!r}, "
            f"tool_offset={self.tool_offset.tolist()}, segments={self.n_segments}, "
            f"link_radii={[round(float(r), 4) for r in self.link_radii]})"
        )

    @property
    def chain_points(self) -> Tuple[Tuple[int, NDArray[np.float64]], ...]:
        """The L + 1 chain points as ``(joint id, offset)`` pairs, base to tool point.

        Point i is fixed in the body of joint ``joint id`` (0: the universe) at
        ``offset`` (3,), metres, in that joint's frame: its world position is
        ``data.oMi[joint].act(offset)`` after Pinocchio's forward kinematics
        (the rows of :meth:`segment_points`). The offsets are zero except for
        the tool point (the tip frame's placement applied to the tool offset),
        and read-only. Segment k runs from point k to point k + 1 and is carried
        by the body of ``segment_joints[k]`` (which may differ from the joint
        of point k when chain points were merged).
        """
        return self._chain_points

    # ---- checks

    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        return _vector(q, "q", self.nq)

    def _dq(self, dq: ArrayLike) -> NDArray[np.float64]:
        return _vector(dq, "dq", self.nv)

    # ---- kinematics

    def chain_positions(self, data: pin.Data) -> NDArray[np.float64]:
        """The L + 1 chain points, (L+1, 3), from ``data.oMi``.

        ``data`` is any ``pinocchio.Data`` of this robot's model (or of a copy
        with frames added) on which the forward kinematics have run; the
        controller passes its own.
        """
        # tolist() once: indexing the placements one by one costs ~1 µs each.
        oMi = data.oMi.tolist()
        return np.array(
            [
                oMi[j].translation if origin else oMi[j].act(local)
                for j, origin, local in zip(
                    self._point_joints, self._point_is_origin, self._point_local
                )
            ]
        ).reshape(-1, 3)

    def check_chain_points(self, points: ArrayLike) -> None:
        """Raise TypeError unless ``points``, the chain points at ``q_home``
        computed by other means (the Rust core's kinematics along
        :meth:`chain_description`), are Pinocchio's to 1e-12 m.
        """
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, np.array(self.q_home, dtype=float))
        if not np.allclose(points, self.chain_positions(data), rtol=0.0, atol=1e-12):
            raise TypeError("unsupported Robot object: its chain points could not be reproduced")

    def chain_description(self):
        """The chain as forward kinematics along its path of joints needs it.

        Returns ``(kinds, axes, placements, idx_q, idx_v, depths, offsets)``:
        per path joint (base to tip) its motion (0 revolute, 1 continuous, 2
        spherical, 3 spherical ZYX, 4 universal), its axes (J, 6), its
        placement in its parent's frame (J, 12: rotation row-major, then
        translation) and where its configuration starts in q and its
        velocity in q̇; per chain point the number of path joints its body
        sits after and its offset in that body's frame. The Rust core
        (``rust/src/kinematics.rs``) computes the chain points from q (and
        their velocities from q̇) with it, without reading Pinocchio's
        placements one by one.
        """
        model = self.model
        path = [int(j) for j in model.supports[self._tip_joint]][1:]
        kinds, axes, placements, idx_q, idx_v = [], [], [], [], []
        for j in path:
            jm = model.joints[j]
            name = jm.shortname()
            axis = np.zeros(6)
            if name == "JointModelSpherical":
                kind = 2
            elif name == "JointModelSphericalZYX":
                kind = 3
            elif name == "JointModelUniversal":
                kind = 4
                e = jm.extract()
                axis[:3], axis[3:] = e.axis1, e.axis2
            else:  # revolute and continuous: the axis is the motion subspace's
                jd = jm.createData()
                jm.calc(jd, pin.neutral(model))
                axis[:3] = np.asarray(jd.S).reshape(6, -1)[3:, 0]
                kind = 0 if jm.nq == 1 else 1
            kinds.append(kind)
            axes.append(axis)
            M = model.jointPlacements[j]
            placements.append(np.concatenate([np.asarray(M.rotation).ravel(), M.translation]))
            idx_q.append(int(jm.idx_q))
            idx_v.append(int(jm.idx_v))
        depth = {0: 0, **{j: i + 1 for i, j in enumerate(path)}}
        depths = [depth[j] for j in self._point_joints]
        return (
            kinds,
            np.array(axes, dtype=float).reshape(-1, 6),
            np.array(placements, dtype=float).reshape(-1, 12),
            idx_q,
            idx_v,
            depths,
            np.array(self._point_local, dtype=float).reshape(-1, 3),
        )

    def rigid_bodies(self) -> Optional["_core.RigidBodies"]:
        """The model's rigid bodies for the Rust core's dynamics, or None.

        ``rust/src/dynamics.rs`` computes what Pinocchio's ``crba`` (with the
        armature) and ``nonLinearEffects`` do for a tree of revolute and
        prismatic joints (about or along any axis), so that a simulation can
        run its whole loop in Rust (:mod:`dangerfield.simulation`). None for
        a model with any other joint (continuous, spherical, free flyer, …):
        such a model is simulated with Pinocchio's calls instead. Built once
        and cached.
        """
        if self._rigid_bodies is False:
            self._rigid_bodies = _rigid_bodies(self.model)
        return self._rigid_bodies

    def _fill_positions(self) -> None:
        """Chain points into ``_pos`` from ``data.oMi`` (kinematics already run)."""
        oMi = self.data.oMi
        pos = self._pos
        for i, j in enumerate(self._point_joints):
            M = oMi[j]
            if self._point_is_origin[i]:
                pos[i] = M.translation
            else:
                pos[i] = M.rotation @ self._point_local[i] + M.translation

    def segments(
        self, q: ArrayLike, dq: ArrayLike
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The chain's segments and their endpoint velocities in the world frame.

        Parameters
        ----------
        q : (nq,) array_like
            Configuration.
        dq : (nv,) array_like
            Joint velocity.

        Returns
        -------
        r_a, v_a, r_b, v_b : (L, 3) ndarrays
            Segment k runs from ``r_a[k]`` to ``r_b[k]`` (``r_b[k] == r_a[k+1]``),
            from the base to the tool point; ``v_a``, ``v_b`` are the linear
            velocities of those endpoints. The arguments of
            :func:`dangerfield.cumulative_field`.
        """
        q = self._q(q)
        dq = self._dq(dq)
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, dq)
        oMi, vel_local = data.oMi, data.v
        pos, vel = self._pos, self._vel
        for i, j in enumerate(self._point_joints):
            M = oMi[j]
            R = M.rotation
            v = vel_local[j]
            if self._point_is_origin[i]:
                pos[i] = M.translation
                vel[i] = R @ v.linear
            else:
                p = self._point_local[i]
                w = v.angular
                lin = v.linear
                pos[i] = R @ p + M.translation
                vel[i] = R @ (
                    lin
                    + (
                        w[1] * p[2] - w[2] * p[1],
                        w[2] * p[0] - w[0] * p[2],
                        w[0] * p[1] - w[1] * p[0],
                    )
                )
        p_out = pos.copy()
        v_out = vel.copy()
        return p_out[:-1], v_out[:-1], p_out[1:], v_out[1:]

    def segment_points(self, q: ArrayLike) -> NDArray[np.float64]:
        """The L + 1 chain points (base, distinct joint origins, tool point), (L+1, 3)."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, q)
        self._fill_positions()
        return self._pos.copy()

    def tool_point(self, q: ArrayLike) -> NDArray[np.float64]:
        """World position of the tool point (tip frame origin + tool offset), (3,)."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMi[self._tip_joint].act(self._tool_local), dtype=float)

    def tool_jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Translational Jacobian of the tool point, world-aligned, (3, nv).

        ``tool_jacobian(q) @ dq`` is the tool point's linear velocity in the
        world frame.
        """
        q = self._q(q)
        model, data = self.model, self.data
        j = self._tip_joint
        if j == 0 or self.nv == 0:
            return np.zeros((3, self.nv))
        pin.computeJointJacobians(model, data, q)
        J = self._joint_jacobian(j)
        M = data.oMi[j]
        r = M.rotation @ self._tool_local  # from the joint origin to the tool point
        return J[:3] + np.cross(J[3:].T, r).T

    def _joint_jacobian(self, j: int) -> NDArray[np.float64]:
        """Joint j's world-aligned Jacobian (6, nv) after computeJointJacobians
        (Pinocchio returns a (6,) vector for nv = 1)."""
        return np.asarray(pin.getJointJacobian(self.model, self.data, j, _LWA)).reshape(6, self.nv)

    def closest_points(
        self, q: ArrayLike, points: ArrayLike
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """For every point and segment, the point of the segment closest to it.

        Parameters
        ----------
        q : (nq,) array_like
        points : (N, 3) or (3,) array_like
            Obstacle points, world frame, metres.

        Returns
        -------
        closest : (N, L, 3) ndarray
            ``closest[j, k]`` is the point of segment k closest to ``points[j]``.
        t : (N, L) ndarray
            Its parameter along the segment, in [0, 1] (0 at ``r_a[k]``).
        distances : (N, L) ndarray
            ``|points[j] - closest[j, k]|``.

        The leading axis is dropped for a single (3,) point.
        """
        q = self._q(q)
        pts, single = _points(points)
        pin.forwardKinematics(self.model, self.data, q)
        self._fill_positions()
        closest, t, dist = self._closest(pts)
        if single:
            return closest[0], t[0], dist[0]
        return closest, t, dist

    def _closest(self, pts: NDArray[np.float64]):
        a = self._pos[:-1]
        e = self._pos[1:] - a  # (L, 3), never zero
        w = pts[:, None, :] - a[None, :, :]  # (N, L, 3)
        t = np.einsum("nlk,lk->nl", w, e) / np.einsum("lk,lk->l", e, e)
        np.clip(t, 0.0, 1.0, out=t)
        closest = a[None, :, :] + t[:, :, None] * e[None, :, :]
        dist = np.linalg.norm(pts[:, None, :] - closest, axis=2)
        return closest, t, dist

    def closest_point_jacobians(self, q: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
        """Jacobians ``J(q, j, k)`` of eq. (19), (N, L, 3, nv).

        ``J[j, k]`` is the translational Jacobian (world-aligned) of the
        material point of segment k's body that is, at ``q``, the point of
        segment k closest to ``points[j]``: ``J_v − [c − o]× J_ω`` with
        ``J_v``, ``J_ω`` the body joint's Jacobian (``LOCAL_WORLD_ALIGNED``)
        and ``c − o`` the offset of the closest point from the joint origin.
        The point is held fixed on the body, not re-projected as q moves.
        Zero for a segment fixed to the base. The leading axis is dropped for
        a single (3,) point.
        """
        q = self._q(q)
        pts, single = _points(points)
        model, data = self.model, self.data
        if self.nv == 0:
            pin.forwardKinematics(model, data, q)
        else:
            pin.computeJointJacobians(model, data, q)  # also runs the kinematics
        self._fill_positions()
        closest, _, _ = self._closest(pts)
        jv, jw, origins = self._jv, self._jw, self._origins
        for k, j in enumerate(self.segment_joints):
            if j == 0:
                jv[k] = 0.0
                jw[k] = 0.0
                origins[k] = 0.0
                continue
            J = self._joint_jacobian(int(j))
            jv[k] = J[:3]
            jw[k] = J[3:]
            origins[k] = data.oMi[int(j)].translation
        r = closest - origins[None, :, :]  # (N, L, 3)
        # column c of the point Jacobian: Jv[:, c] + Jw[:, c] × r
        cross = np.cross(jw.transpose(0, 2, 1)[None, :, :, :], r[:, :, None, :])  # (N, L, nv, 3)
        jac = jv[None, :, :, :] + cross.transpose(0, 1, 3, 2)
        return jac[0] if single else jac

    def distances(self, q: ArrayLike, obstacles) -> NDArray[np.float64]:
        """Distances between obstacles and the links' capsules, (N, L), metres.

        ``obstacles``: a :class:`dangerfield.obstacles.Obstacles` or (N, 3)
        points. Entry ``[j, k]`` is the distance between obstacle j's surface
        and segment k's capsule (its radius :attr:`link_radii`); ≤ 0 is contact.
        """
        from .obstacles import as_obstacles

        q = self._q(q)
        obs = as_obstacles(obstacles)
        pin.forwardKinematics(self.model, self.data, q)
        return _core.link_distances(obs.rows, self.chain_positions(self.data), self.link_radii)

    # ---- the danger field of the robot

    def field(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        points: ArrayLike,
        *,
        k1: float = 1.0,
        k2: float = 1.0,
        gamma: float = 1.0,
        weighting: str = "parameter",
    ) -> NDArray[np.float64]:
        """CDF at the points, :func:`dangerfield.cumulative_field` on :meth:`segments`."""
        return _field.cumulative_field(
            points, *self.segments(q, dq), k1=k1, k2=k2, gamma=gamma, weighting=weighting
        )

    def field_gradient(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        points: ArrayLike,
        *,
        k1: float = 1.0,
        k2: float = 1.0,
        gamma: float = 1.0,
        weighting: str = "parameter",
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(CDF, ∇CDF) at the points, :func:`dangerfield.cumulative_field_gradient`."""
        return _field.cumulative_field_gradient(
            points, *self.segments(q, dq), k1=k1, k2=k2, gamma=gamma, weighting=weighting
        )

    def danger_vector(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        points: ArrayLike,
        *,
        k1: float = 1.0,
        k2: float = 1.0,
        gamma: float = 1.0,
        weighting: str = "parameter",
    ) -> NDArray[np.float64]:
        """The danger vector of eq. (10) at the points, :func:`dangerfield.danger_vector`."""
        return _field.danger_vector(
            points, *self.segments(q, dq), k1=k1, k2=k2, gamma=gamma, weighting=weighting
        )


def _rigid_bodies(model: pin.Model) -> Optional["_core.RigidBodies"]:
    """:meth:`Robot.rigid_bodies` of a model."""
    kinds, axes, placements, indices, masses, coms, inertias, armature = ([] for _ in range(8))
    for j in range(1, model.njoints):
        jm = model.joints[j]
        name = jm.shortname()
        if jm.nq != 1 or jm.nv != 1 or name not in _ONE_AXIS_JOINTS:
            return None
        jd = jm.createData()
        jm.calc(jd, pin.neutral(model))
        S = np.asarray(jd.S).reshape(6)  # (linear, angular) in the joint frame
        prismatic = name.startswith("JointModelP")
        kinds.append(1 if prismatic else 0)
        axes.append(S[:3] if prismatic else S[3:])
        M = model.jointPlacements[j]
        placements.append(np.concatenate([np.asarray(M.rotation).ravel(), M.translation]))
        indices.append(int(jm.idx_v))
        inertia = model.inertias[j]
        masses.append(inertia.mass)
        coms.append(np.asarray(inertia.lever))
        inertias.append(np.asarray(inertia.inertia).ravel())
        armature.append(model.armature[jm.idx_v])
    return _core.RigidBodies(
        [int(model.parents[j]) - 1 for j in range(1, model.njoints)],
        kinds,
        np.array(axes, dtype=float).reshape(-1, 3),
        np.array(placements, dtype=float).reshape(-1, 12),
        indices,
        np.array(masses, dtype=float),
        np.array(coms, dtype=float).reshape(-1, 3),
        np.array(inertias, dtype=float).reshape(-1, 9),
        np.array(armature, dtype=float),
        np.array(model.gravity.linear, dtype=float),
    )


def _link_radii(value: Optional[ArrayLike], n: int) -> NDArray[np.float64]:
    if value is None:
        out = np.zeros(n)
    else:
        out = _real_array(np.atleast_1d(value), "link_radii")
        if out.shape == (1,) and np.ndim(value) == 0:
            out = np.full(n, float(out[0]))
        if out.shape != (n,):
            raise ValueError(
                f"link_radii must be a scalar or have shape ({n},) (one per segment), "
                f"got {out.shape}"
            )
        if np.any(out < 0):
            raise ValueError(f"link_radii must be >= 0, got {out.tolist()}")
        out = out.copy()
    out.setflags(write=False)
    return out


def _frame_id(model: pin.Model, tip_frame: Union[str, int, None]) -> int:
    names = [str(f.name) for f in model.frames]
    if tip_frame is None:
        return _default_tip(model)
    if isinstance(tip_frame, (int, np.integer)) and not isinstance(tip_frame, bool):
        if 0 <= int(tip_frame) < len(names):
            return int(tip_frame)
        raise ValueError(
            f"tip frame id {int(tip_frame)} is out of range (0..{len(names) - 1}); "
            f"available frames: {', '.join(names)}"
        )
    if isinstance(tip_frame, str):
        if model.existFrame(tip_frame):
            return int(model.getFrameId(tip_frame))
        raise ValueError(f"unknown tip frame {tip_frame!r}; available frames: {', '.join(names)}")
    raise TypeError(f"tip_frame must be a frame name or id, got {type(tip_frame).__name__}")


def _default_tip(model: pin.Model) -> int:
    """The last frame attached to the deepest joint (for a serial URDF: its last link)."""
    depth = [len(model.supports[j]) for j in range(model.njoints)]
    best, best_depth = 0, -1
    for i, frame in enumerate(model.frames):
        d = depth[frame.parentJoint]
        if d >= best_depth:
            best, best_depth = i, d
    return best


# --------------------------------------------------------------------------
# built-in robots

_INCH = 0.0254

# Puma 560, standard DH (theta offsets zero): (d, a, alpha) per link, metres and
# radians. Transcribed from roboticstoolbox-python 1.5, models/DH/Puma560.py;
# d1 includes the 26.45 in pedestal.
_PUMA560_DH = (
    (26.45 * _INCH, 0.0, math.pi / 2),
    (0.0, 0.4318, 0.0),
    (0.15005, 0.0203, -math.pi / 2),
    (0.4318, 0.0, math.pi / 2),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.0, 0.0),
)
# Per link: mass (kg), centre of mass in DH frame i (m), inertia about the COM
# in frame i (Ixx, Iyy, Izz; products zero; kg m²), motor inertia Jm (kg m²),
# gear ratio G. Corke & Armstrong-Helouvry (ICRA 1994), as in the toolbox.
_PUMA560_DYN = (
    (0.0, (0.0, 0.0, 0.0), (0.0, 0.35, 0.0), 200e-6, -62.6111),
    (17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539), 200e-6, 107.815),
    (4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125), 200e-6, -53.7063),
    (0.82, (0.0, 0.019, 0.0), (1.8e-3, 1.3e-3, 1.8e-3), 33e-6, 76.0364),
    (0.34, (0.0, 0.0, 0.0), (0.3e-3, 0.4e-3, 0.3e-3), 33e-6, 71.923),
    (0.09, (0.0, 0.0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3), 33e-6, 76.686),
)
_PUMA560_QLIM_DEG = ((-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266))
_PUMA560_QN = (0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0)
_PUMA560_TOOL = (0.0, 0.0, 0.2)
# Capsule radii of the segments each joint's body carries (pedestal column,
# upper arm, shoulder offset, forearm, wrist, tool), metres: the Puma 560's
# housings, from its published dimensions, rounded up.
_PUMA560_RADII = {
    "joint1": 0.10,
    "joint2": 0.09,
    "joint3": 0.08,
    "joint4": 0.06,
    "joint5": 0.05,
    "joint6": 0.04,
}


def _dh_transform(d: float, a: float, alpha: float) -> pin.SE3:
    """Tz(d)·Tx(a)·Rx(alpha): the fixed part of a standard DH link transform."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return pin.SE3(rot, np.array([a, 0.0, d]))


def puma560_model() -> pin.Model:
    """The Puma 560 as a pinocchio.Model (see the module docstring).

    Joint i rotates about z of DH frame i-1; DH frame i (``"link<i>"``) is
    ``Tz(d_i)·Tx(a_i)·Rx(alpha_i)`` from joint i's frame, and link i's inertia,
    given in frame i, is attached to joint i. Joint i+1 sits at frame i.
    """
    model = pin.Model()
    model.name = "puma560"
    model.addFrame(pin.Frame("link0", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    parent, placement = 0, pin.SE3.Identity()
    lower, upper, armature = [], [], []
    for i, ((d, a, alpha), (m, com, inertia, jm, g)) in enumerate(
        zip(_PUMA560_DH, _PUMA560_DYN), start=1
    ):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        X = _dh_transform(d, a, alpha)
        body = pin.Inertia(m, np.array(com), np.diag(inertia))
        model.appendBodyToJoint(jid, X.act(body), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"link{i}", jid, X, pin.FrameType.OP_FRAME))
        lo, hi = _PUMA560_QLIM_DEG[i - 1]
        lower.append(math.radians(lo))
        upper.append(math.radians(hi))
        armature.append(jm * g * g)
        parent, placement = jid, X
    model.lowerPositionLimit = np.array(lower)
    model.upperPositionLimit = np.array(upper)
    model.armature = np.array(armature)
    return model


def _example_robot_data_dir() -> Path:
    """example-robot-data's ``robots`` directory.

    ``$EXAMPLE_ROBOT_DATA_MODEL_DIR`` if set, else the installed
    distribution's files, else the cmeel prefix Pinocchio is installed in.
    """
    candidates = []
    env = os.environ.get("EXAMPLE_ROBOT_DATA_MODEL_DIR")
    if env:
        candidates.append(Path(env))
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        dist = None
    if dist is not None:
        marker = "share/example-robot-data/robots/"
        for f in dist.files or ():
            s = str(f).replace(os.sep, "/")
            if marker in s:
                candidates.append(
                    Path(str(dist.locate_file(s[: s.index(marker) + len(marker) - 1])))
                )
                break
    pin_file = Path(pin.__file__).resolve()
    for parent in pin_file.parents:
        if parent.name == "cmeel.prefix":
            candidates.append(parent / "share" / "example-robot-data" / "robots")
            break
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(
        "example-robot-data's robots directory was not found (tried "
        + ", ".join(str(c) for c in candidates)
        + "); install it with `pip install example-robot-data` or set EXAMPLE_ROBOT_DATA_MODEL_DIR"
    )


def _urdf_model(path: Path) -> pin.Model:
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        return pin.buildModelFromUrdf(str(path))
    except Exception as exc:
        raise ValueError(f"could not build a model from the URDF file {path}: {exc}") from None


def collision_radii(
    robot: "Robot", urdf: Union[str, "os.PathLike[str]"], package_dirs=()
) -> NDArray[np.float64]:
    """Capsule radii of a robot's segments from a URDF's collision geometry, (L,).

    Each segment's radius is the smallest that makes its capsule (at
    ``robot.q_home``) contain the collision geometry assigned to it: the
    geometry of the bodies that carry the segment, and that of a body that
    carries none (its joint origin merged with a neighbour's) goes to the
    nearest segment. Meshes count by their vertices, spheres and capsules by
    their centres plus radius, cylinders by their rim, boxes by their corners.
    A segment with no geometry gets 0; a URDF without collision geometry, or
    whose meshes cannot be loaded, gives zeros.
    """
    path = Path(os.fspath(urdf))
    L = robot.n_segments
    try:
        geom = pin.buildGeomFromUrdf(
            robot.model,
            str(path),
            pin.GeometryType.COLLISION,
            package_dirs=[str(d) for d in package_dirs] or None,
        )
    except Exception:  # no or unloadable collision geometry: no radii from it
        return np.zeros(L)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.q_home)
    chain = robot.chain_positions(data)
    a, e = chain[:-1], chain[1:] - chain[:-1]
    carried = {}
    for k, j in enumerate(robot.segment_joints):
        carried.setdefault(int(j), []).append(k)
    radii = np.zeros(L)
    for obj in geom.geometryObjects:
        local, pad = _geometry_points(obj.geometry)
        if local is None:
            continue
        world = data.oMi[obj.parentJoint] * obj.placement
        pts = local @ world.rotation.T + world.translation  # (n, 3)
        w = pts[:, None, :] - a[None]
        t = np.clip(np.einsum("nlk,lk->nl", w, e) / np.einsum("lk,lk->l", e, e), 0.0, 1.0)
        dist = np.linalg.norm(w - t[:, :, None] * e[None], axis=2)  # (n, L)
        segs = carried.get(int(obj.parentJoint))
        sub = dist if segs is None else dist[:, segs]
        owner = np.argmin(sub, axis=1)
        ids = np.arange(L) if segs is None else np.asarray(segs)
        for k in np.unique(owner):
            radii[ids[k]] = max(radii[ids[k]], float(sub[owner == k, k].max()) + pad)
    return radii


def _geometry_points(shape):
    """Points (n, 3) in the shape's frame whose capsule cover is the shape's,
    and the padding to add to their distances; (None, 0) for unknown shapes."""
    kind = type(shape).__name__
    if kind.startswith("BVHModel") or kind.startswith("Convex"):
        try:
            return np.asarray(shape.vertices(), dtype=float).reshape(-1, 3), 0.0
        except Exception:
            return None, 0.0
    if kind == "Sphere":
        return np.zeros((1, 3)), float(shape.radius)
    if kind == "Capsule":
        h = float(shape.halfLength)
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(shape.radius)
    if kind == "Cylinder":
        h, r = float(shape.halfLength), float(shape.radius)
        ang = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
        rim = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(ang)])
        return np.vstack([rim + [0.0, 0.0, -h], rim + [0.0, 0.0, h]]), 0.0
    if kind == "Box":
        hx, hy, hz = (float(x) for x in np.asarray(shape.halfSide))
        c = np.array(
            [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        )
        return c, 0.0
    return None, 0.0


def _panda() -> Tuple[pin.Model, dict]:
    path = _example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    full = _urdf_model(path)
    locked = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    model.name = "panda"
    defaults = dict(
        urdf=path,
        tip_frame="panda_hand",
        tool_offset=(0.0, 0.0, 0.1034),
        q_home=(0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
    )
    return model, defaults


def _ur5() -> Tuple[pin.Model, dict]:
    path = _example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    model = _urdf_model(path)
    model.name = "ur5"
    defaults = dict(
        urdf=path,
        tip_frame="tool0",
        tool_offset=(0.0, 0.0, 0.0),
        q_home=(0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0),
    )
    return model, defaults


def _puma560() -> Tuple[pin.Model, dict]:
    return puma560_model(), dict(
        tip_frame="link6", tool_offset=_PUMA560_TOOL, q_home=_PUMA560_QN, link_radii=_PUMA560_RADII
    )


_BUILTINS = {"puma560": _puma560, "panda": _panda, "ur5": _ur5}


def _package_dirs(path: Path):
    """Where ``package://`` mesh paths of a URDF may resolve: its folder and
    those above it (a package's share directory holds the package)."""
    return list(path.resolve().parents)


def load(
    name_or_urdf: Union[str, "os.PathLike[str]"],
    *,
    tip_frame: Union[str, int, None] = None,
    tool_offset: Optional[ArrayLike] = None,
) -> Robot:
    """A built-in robot by name, or a robot from a URDF file.

    Parameters
    ----------
    name_or_urdf : str or path-like
        One of ``"puma560"``, ``"panda"``, ``"ur5"`` (any case; see the module
        docstring), or the path of a URDF file (a ``Path``, or a string that
        ends in ``.urdf`` or contains a path separator). Only the kinematic and
        dynamic model is built; meshes are not loaded.
    tip_frame : str or int, optional
        Frame carrying the tool. Default: the robot's documented tip for a
        built-in robot; for a URDF, the last frame attached to the deepest
        joint, i.e. the last link of a serial chain.
    tool_offset : (3,) array_like, optional
        Tool point in the tip frame, metres. Default: the built-in robot's
        documented offset, zeros for a URDF.

    Raises
    ------
    ValueError
        Unknown robot name (the message lists the known names), a file that is
        not a valid URDF (the message names it), an unknown tip frame (the
        message lists the available frames), a bad ``tool_offset``.
    FileNotFoundError
        The URDF file does not exist.
    """
    key = name_or_urdf.lower() if isinstance(name_or_urdf, str) else None
    if key in _BUILTINS:
        model, defaults = _BUILTINS[key]()
        robot = Robot(
            model,
            defaults["tip_frame"] if tip_frame is None else tip_frame,
            tool_offset=defaults["tool_offset"] if tool_offset is None else tool_offset,
            name=key,
            q_home=defaults["q_home"],
            link_radii=defaults.get("link_radii"),
        )
        if "urdf" in defaults:
            radii = collision_radii(
                robot, defaults["urdf"], package_dirs=_package_dirs(defaults["urdf"])
            )
            robot = Robot(
                model,
                robot.tip_frame,
                tool_offset=robot.tool_offset,
                name=key,
                q_home=robot.q_home,
                link_radii=radii,
            )
        return robot
    if isinstance(name_or_urdf, os.PathLike) or (
        isinstance(name_or_urdf, str)
        and (
            name_or_urdf.lower().endswith(".urdf")
            or os.sep in name_or_urdf
            or "/" in name_or_urdf
            or os.path.exists(name_or_urdf)
        )
    ):
        path = Path(os.fspath(name_or_urdf)).expanduser()
        model = _urdf_model(path)
        robot = Robot(model, tip_frame, tool_offset=tool_offset, name=model.name or path.stem)
        radii = collision_radii(robot, path, package_dirs=_package_dirs(path))
        return Robot(
            model,
            robot.tip_frame,
            tool_offset=robot.tool_offset,
            name=robot.name,
            link_radii=radii,
        )
    if isinstance(name_or_urdf, str):
        raise ValueError(
            f"unknown robot {name_or_urdf!r}; known robots: {', '.join(KNOWN_ROBOTS)} "
            "(or give the path of a URDF file)"
        )
    raise TypeError(
        f"name_or_urdf must be a robot name or a URDF path, got {type(name_or_urdf).__name__}"
    )
