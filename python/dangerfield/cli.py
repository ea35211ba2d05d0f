"""The ``dangerfield`` command line: ``demo``, ``simulate`` and ``plot``.

Each subcommand's options live next to the code that runs it (its module's
``register_cli``), so this file only assembles them and turns the errors a
user can cause into one-line messages instead of tracebacks.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional

from . import __version__, plots, simulation


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dangerfield",
        description=(
            "Kinetostatic danger field (Lacevic & Rocco, IROS 2010): demo, simulations, plots."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="the paper's first simulation (Puma 560, 'line')")
    demo.set_defaults(func=simulation.run_demo)
    simulation.register_cli(sub)
    plots.register_cli(sub)
    return parser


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
