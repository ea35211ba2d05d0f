"""Print README's scenario tables: every scenario for the Puma 560 and the Panda.

    python benches/scenario_table.py

Each row is what ``dangerfield simulate SCENARIO --robot ROBOT`` writes into
summary.json (one run per controller)."""

from __future__ import annotations

import math

from dangerfield import simulate


def fmt(x, digits=4):
    return "inf" if x == math.inf else f"{x:.{digits}g}"


def main() -> None:
    print(
        "| run | max danger | task only | m crossings of 0.5 | kinetic share at peak "
        "(task only) | max tool error | final tool error | min distance |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for scenario in ("line", "circle"):
        for robot in ("puma560", "panda"):
            s = simulate(scenario, robot).summary
            b = s["runs"]["baseline"]
            print(
                f"| {robot} {scenario} | {fmt(s['max_danger'])} | {fmt(b['max_danger'])} | "
                f"{s['m_transitions']} | {b['kinetic_share_at_peak']:.0%} | "
                f"{s['max_ee_error'] * 1e3:.3g} mm | {s['final_ee_error'] * 1e3:.2g} mm | "
                f"{s['min_distance'] * 1e3:.0f} mm "
                f"(task only {fmt(b['min_distance'] * 1e3, 3)} mm) |"
            )
    print()
    print(
        "| crossing | controller | max danger | kinetic share at peak | m crossings of 0.5 "
        "| least s | max tool error | min distance | task delay | final offset | max torque step |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for robot in ("puma560", "panda"):
        s = simulate("crossing", robot).summary
        for name in ("baseline", "paper", "speed_scaling"):
            r = s["runs"][name]
            print(
                f"| {robot} | {name} | {fmt(r['max_danger'])} | {r['kinetic_share_at_peak']:.0%} | "
                f"{r['m_transitions']} | {r['min_s']:.2f} | {r['max_ee_error'] * 1e3:.3g} mm | "
                f"{r['min_distance'] * 1e3:.0f} mm | "
                f"{r['task_delay']:.2f} s | {r['final_offset'] * 1e3:.2g} mm | "
                f"{r['max_torque_step']:.3g} N·m |"
            )


if __name__ == "__main__":
    main()
