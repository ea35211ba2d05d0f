"""People as obstacles: arms and upper bodies as chains of capsules.

A human arm is three capsules, upper arm (shoulder → elbow), forearm
(elbow → wrist) and hand (wrist → hand tip), each with the velocities of its
two ends, so a moving arm is a moving, bending obstacle
(:class:`dangerfield.obstacles.Obstacles`).

Default radii (metres), :data:`ARM_RADII` and :data:`BODY_RADII`: roughly a
50th-percentile adult with light clothing (upper-arm circumference ≈ 0.31 m,
forearm ≈ 0.27 m, hand breadth ≈ 0.09 m, chest breadth ≈ 0.32 m, head breadth
≈ 0.155 m; ISO 7250-1 / ANSUR II order of magnitude), rounded up:

* upper arm 0.050, forearm 0.045, hand 0.045;
* torso 0.16 (a capsule from pelvis to neck), head 0.11 (a sphere at the
  head point).
"""

from __future__ import annotations

from typing import Mapping, Optional

import numpy as np
from numpy.typing import ArrayLike

from .obstacles import Obstacles, _rows

__all__ = ["ARM_RADII", "BODY_RADII", "ARM_POINTS", "arm", "upper_body"]

#: Radii of the three capsules of an arm, metres.
ARM_RADII = {"upper_arm": 0.050, "forearm": 0.045, "hand": 0.045}
#: Radii of the torso capsule and the head sphere, metres.
BODY_RADII = {"torso": 0.16, "head": 0.11}
#: The four points of an arm, in order.
ARM_POINTS = ("shoulder", "elbow", "wrist", "hand")


def arm(
    shoulder: ArrayLike,
    elbow: ArrayLike,
    wrist: ArrayLike,
    hand: ArrayLike,
    *,
    velocities: Optional[ArrayLike] = None,
    radii: Optional[Mapping[str, float]] = None,
) -> Obstacles:
    """An arm as three capsules: upper arm, forearm, hand.

    Parameters
    ----------
    shoulder, elbow, wrist, hand : (3,) array_like
        The joint centres and the hand tip, metres.
    velocities : (4, 3) array_like, optional
        Velocities of those four points (m/s), in that order. Default at rest.
    radii : mapping, optional
        Overrides of :data:`ARM_RADII` (keys ``"upper_arm"``, ``"forearm"``,
        ``"hand"``).

    Returns
    -------
    Obstacles
        Three capsules, in the order upper arm, forearm, hand.
    """
    pts = np.vstack([_rows(p, name) for p, name in zip((shoulder, elbow, wrist, hand), ARM_POINTS)])
    vel = np.zeros((4, 3)) if velocities is None else _rows(velocities, "velocities", 4)
    r = _merge_radii(ARM_RADII, radii, "radii")
    return Obstacles.capsules(
        pts[:3], pts[1:], [r["upper_arm"], r["forearm"], r["hand"]], va=vel[:3], vb=vel[1:]
    )


def upper_body(
    points: Mapping[str, ArrayLike],
    velocities: Optional[Mapping[str, ArrayLike]] = None,
    *,
    arms: tuple = ("left", "right"),
    radii: Optional[Mapping[str, float]] = None,
) -> Obstacles:
    """A torso, a head and arms as capsules and a sphere.

    Parameters
    ----------
    points : mapping
        ``"pelvis"``, ``"neck"``, ``"head"`` and, per arm ``side`` in ``arms``,
        ``"<side>_shoulder"``, ``"<side>_elbow"``, ``"<side>_wrist"``,
        ``"<side>_hand"``; each (3,), metres.
    velocities : mapping, optional
        The same keys (any missing: at rest), m/s.
    arms : tuple of str, default ("left", "right")
        Which arms to include.
    radii : mapping, optional
        Overrides of :data:`BODY_RADII` and :data:`ARM_RADII`.

    Returns
    -------
    Obstacles
        Torso capsule, head sphere, then three capsules per arm.
    """
    velocities = dict(velocities or {})
    unknown = set(velocities) - set(points)
    if unknown:
        raise ValueError(f"velocities has keys without a point: {sorted(unknown)}")

    def point(key):
        if key not in points:
            raise ValueError(f"points must have a {key!r} entry")
        return _rows(points[key], key)[0]

    def velocity(key):
        return np.zeros(3) if key not in velocities else _rows(velocities[key], key)[0]

    r = _merge_radii({**BODY_RADII, **ARM_RADII}, radii, "radii")
    parts = [
        Obstacles.capsules(
            point("pelvis"), point("neck"), r["torso"], velocity("pelvis"), velocity("neck")
        ),
        Obstacles.spheres(point("head"), r["head"], velocity("head")),
    ]
    for side in arms:
        keys = [f"{side}_{p}" for p in ARM_POINTS]
        parts.append(
            arm(
                *(point(k) for k in keys),
                velocities=np.array([velocity(k) for k in keys]),
                radii={k: r[k] for k in ARM_RADII},
            )
        )
    return Obstacles.concatenate(parts)


def _merge_radii(defaults, overrides, name):
    out = dict(defaults)
    for key, value in (overrides or {}).items():
        if key not in defaults:
            raise ValueError(f"{name} has an unknown key {key!r}; known: {', '.join(defaults)}")
        v = float(value)
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name}[{key!r}] must be a finite number >= 0, got {value!r}")
        out[key] = v
    return out
