"""The ``dangerfield`` command line: ``demo``, ``simulate``, ``plan`` and ``plot``.

This file assembles the subcommands and turns the errors a user can cause
into one-line messages instead of tracebacks: a bad argument or value
(``ValueError``) or a file-system error (any ``OSError``) exits with 2, Ctrl-C
with 130. Outputs are written as a set, atomically
(:func:`dangerfield.report.write_outputs`): an interrupted or failed command
leaves the previous outputs or a complete new set.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional

from . import __version__, plots, report, scenarios, simulation


def _print_summary(summary: Dict[str, Any]) -> None:
    flat = {k: v for k, v in summary.items() if k != "runs"}
    width = max(len(k) for k in flat)
    for key, value in flat.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
            if key.endswith("ee_error") or key == "final_offset":
                text += f" m ({value * 1e3:.3g} mm)"
        else:
            text = str(value)
        print(f"  {key:<{width}}  {text}")
    others = [n for n in summary.get("runs", {}) if n != summary.get("primary")]
    for name in others:
        s = summary["runs"][name]
        print(
            f"  [{name}] max_danger {s['max_danger']:.4g}, m_transitions {s['m_transitions']}, "
            f"min_distance {s['min_distance']:.3g} m, max_ee_error {s['max_ee_error'] * 1e3:.3g} mm"
        )


def _cli_simulate(args: argparse.Namespace) -> int:
    robot_name = Path(args.robot).stem if args.robot.lower().endswith(".urdf") else args.robot
    out = args.out or f"dangerfield-{robot_name}-{args.scenario}"
    report.check_output_dir(out)  # before the run, not after it
    result = simulation.simulate(
        args.scenario,
        args.robot,
        duration=args.duration,
        dt=args.dt,
        progress=not args.no_progress,
    )
    paths = report.write_outputs(result, out, gif=args.gif)
    print(f"wrote {', '.join(p.name for p in paths.values())} to {Path(out).resolve()}")
    _print_summary(result.summary)
    return 0


def _cli_demo(args: argparse.Namespace) -> int:
    out = Path("dangerfield-demo")
    report.check_output_dir(out)
    result = simulation.simulate("line", "puma560", progress=not args.no_progress)
    paths = report.write_outputs(result, out)
    print(
        "Danger field control, Section VI 'line' scenario on the Puma 560: the tool point is held "
        "while a sphere approaches; the arm moves in its null space."
    )
    print(f"wrote {', '.join(p.name for p in paths.values())} to {out.resolve()}")
    _print_summary(result.summary)
    return 0


def _cli_plan(args: argparse.Namespace) -> int:
    from . import planning

    robot_name = Path(args.robot).stem if args.robot.lower().endswith(".urdf") else args.robot
    out = args.out or f"dangerfield-plan-{robot_name}-{args.scene}"
    report.check_output_dir(out)
    try:
        *_, summary, paths = planning.run(
            args.robot,
            out,
            scene_name=args.scene,
            planner=args.planner,
            time_limit=args.time_limit,
            iterations=args.iterations,
            seed=args.seed,
            speed=args.speed,
            progress=not args.no_progress,
        )
    except planning.NoSolutionError as exc:
        print(f"dangerfield plan: no solution: {exc}; nothing written", file=sys.stderr)
        return 1
    print(f"wrote {', '.join(p.name for p in paths.values())} to {Path(out).resolve()}")
    _print_summary(summary)
    return 0


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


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
    demo.add_argument("--no-progress", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cli_demo)

    p = sub.add_parser(
        "simulate",
        help="the simulations of Section VI (Figs. 4–7) and the crossing scenario",
        description="Run a scenario with each of its controllers and write summary.json, "
        "timeseries*.csv, obstacles.csv and PNG figures (dangerfield.report).",
    )
    p.add_argument(
        "scenario",
        choices=scenarios.SCENARIOS,
        help="line: Figs. 4–5; circle: Figs. 6–7; crossing: a stroke next to a human arm",
    )
    p.add_argument(
        "--robot",
        default="puma560",
        help="puma560, panda, ur5 or the path of a URDF file (default %(default)s)",
    )
    p.add_argument(
        "--out", default=None, help="output directory (default ./dangerfield-ROBOT-SCENARIO)"
    )
    p.add_argument(
        "--duration",
        type=_positive_float,
        default=None,
        help="t_f in s (default: 5 for line and circle, 10 for crossing)",
    )
    p.add_argument(
        "--dt", type=_positive_float, default=scenarios.DT, help="step in s (default %(default)s)"
    )
    p.add_argument("--gif", action="store_true", help="also write animation.gif")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_simulate)
    _add_plan_parser(sub)
    plots.register_cli(sub)
    return parser


def _add_plan_parser(sub) -> None:
    from .planning import PLANNERS, SCENES

    p = sub.add_parser(
        "plan",
        help="danger-aware motion planning on OMPL, beside the length-optimal path",
        description="Plan a scene's path with the danger objective and with path length "
        "(same planner, seed and budget) and write summary.json, path.csv, path_baseline.csv "
        "and PNG figures (dangerfield.planning).",
    )
    p.add_argument(
        "--robot",
        default="puma560",
        help="puma560, panda, ur5 or the path of a URDF file (default %(default)s)",
    )
    p.add_argument("--scene", choices=SCENES, default="arm", help="default %(default)s")
    p.add_argument("--planner", choices=PLANNERS, default="RRTstar", help="default %(default)s")
    p.add_argument(
        "--time-limit", type=_positive_float, default=10.0, help="s per path (default %(default)s)"
    )
    p.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="stop each path after this many iterations (reproducible with --seed)",
    )
    p.add_argument("--seed", type=int, default=1, help="OMPL's seed, >= 1 (default %(default)s)")
    p.add_argument(
        "--speed",
        type=_positive_float,
        default=1.0,
        help="joint speed, rad/s (default %(default)s)",
    )
    p.add_argument(
        "--out", default=None, help="output directory (default ./dangerfield-plan-ROBOT-SCENE)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_plan)


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(
            f"dangerfield {args.command}: interrupted; previous outputs, if any, are unchanged",
            file=sys.stderr,
        )
        return 130
    except (ValueError, OSError, MemoryError) as exc:
        print(f"dangerfield {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
