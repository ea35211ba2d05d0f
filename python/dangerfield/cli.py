"""The ``dangerfield`` command line: ``demo``, ``simulate`` and ``plot``.

Each subcommand's options live next to the code that runs it (its module's
``register_cli``), so this file only assembles them and turns the errors a
user can cause into one-line messages instead of tracebacks.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional

import numpy as np


def _demo_table(args: argparse.Namespace) -> int:
    """Field values and gradients around a sample moving 3-link planar chain."""
    from . import cumulative_field_gradient

    # A 3-link chain in the xy-plane rotating about z at 1 rad/s.
    joints = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.3], [0.7, 0.0, 0.5], [0.8, 0.0, 0.8]])
    omega = np.array([0.0, 0.0, 1.0])
    vel = np.cross(omega, joints)
    r_a, r_b, v_a, v_b = joints[:-1], joints[1:], vel[:-1], vel[1:]
    points = np.array(
        [[0.5, 0.3, 0.4], [0.5, -0.3, 0.4], [1.0, 0.0, 1.0], [0.2, 0.0, 0.6], [2.0, 1.0, 0.5]]
    )
    values, grads = cumulative_field_gradient(points, r_a, v_a, r_b, v_b)
    print("Danger field of a 3-link chain rotating at 1 rad/s about z (k1 = k2 = gamma = 1)")
    print(f"{'point (m)':>26}  {'CDF':>10}  {'grad CDF (1/m)':>36}")
    for p, v, g in zip(points, values, grads):
        pt = "(" + ", ".join(f"{c:5.2f}" for c in p) + ")"
        gr = "(" + ", ".join(f"{c:10.4f}" for c in g) + ")"
        print(f"{pt:>26}  {v:10.4f}  {gr:>36}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dangerfield",
        description=(
            "Kinetostatic danger field (Lacevic & Rocco, IROS 2010): demo, simulations, plots."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="a short demonstration")
    demo.set_defaults(func=_demo)
    for module in ("simulation", "plots"):
        try:
            mod = __import__(f"dangerfield.{module}", fromlist=["register_cli"])
        except ImportError:
            continue
        register = getattr(mod, "register_cli", None)
        if register is not None:
            register(sub)
    return parser


def _demo(args: argparse.Namespace) -> int:
    try:
        from .simulation import run_demo
    except ImportError:
        return _demo_table(args)
    return run_demo(args)


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, MemoryError) as exc:
        print(f"dangerfield {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
