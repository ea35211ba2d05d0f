#!/usr/bin/env python
"""Two builds of the extension timed in one process, in interleaved rounds.

    python benches/compare_builds.py OLD [NEW] [--rounds 30] [--only single]

OLD and NEW name importable ``_core`` modules (NEW defaults to
``dangerfield._core``): for instance the ``_core.abi3.so`` of a wheel built
at an older commit, copied into a package ``dfold/`` on PYTHONPATH, gives
``dfold._core``. Each round times every case once with each build, in
alternating order, so that whatever else the machine runs weighs on both
alike; the table gives the minimum and the median over the rounds, per call.
The scene is that of benches/conftest.py (the 7-link chain, workspace
points); the single call is spelled out as a control loop writes it.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import conftest as scene  # noqa: E402  (the benches' scene)
from test_bench_states import FAR_SHIFT, _states  # noqa: E402  (its K states of the chain)


def _single(f, point, links):
    r_a, v_a, r_b, v_b = links
    k1, k2, gamma = scene.PARAMS["k1"], scene.PARAMS["k2"], scene.PARAMS["gamma"]
    return lambda: f(point, r_a, v_a, r_b, v_b, k1=k1, k2=k2, gamma=gamma)


def cases(core):
    links = scene.robot_links()
    p1 = scene.workspace_points(1, seed=2)
    p20k = scene.workspace_points(20_000)
    p2m = scene.workspace_points(2_000_000)
    points, state_links = _states(10_000)
    states = (points, *state_links)
    far_states = (points + FAR_SHIFT, *state_links)
    return {
        # name: (callable, calls per round)
        "single call 1x7, (1, 3) point": (_single(core.cumulative_field, p1, links), 2000),
        "single call 1x7, (3,) point": (_single(core.cumulative_field, p1[0], links), 2000),
        "gradient 1x7": (_single(core.cumulative_field_gradient, p1, links), 2000),
        "danger vector 1x7": (_single(core.danger_vector, p1, links), 2000),
        "value 20000x7": (lambda: core.cumulative_field(p20k, *links), 20),
        "value 2e6x7": (lambda: core.cumulative_field(p2m, *links), 1),
        "gradient 2e6x7": (lambda: core.cumulative_field_gradient(p2m, *links), 1),
        "danger vector 2e6x7": (lambda: core.danger_vector(p2m, *links), 1),
        "elementary 2e6": (lambda: core.elementary_field(p2m, links[0][0], links[1][0]), 1),
        "states 10000x7x3": (lambda: core.cumulative_field_states(*states), 5),
        "gradient states 10000x7x3": (lambda: core.cumulative_field_gradient_states(*states), 2),
        "states 10000x7x3 far": (lambda: core.cumulative_field_states(*far_states), 5),
    }


def _time(f, calls):
    t0 = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t0) / calls


def fmt(s):
    return (
        f"{s * 1e9:.0f} ns"
        if s < 1e-6
        else f"{s * 1e6:.2f} µs"
        if s < 1e-3
        else f"{s * 1e3:.2f} ms"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new", nargs="?", default="dangerfield._core")
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--only", default="", help="run only the cases whose name contains this")
    a = ap.parse_args(argv)
    builds = {a.old: cases(importlib.import_module(a.old))}
    builds[a.new] = cases(importlib.import_module(a.new))
    names = [c for c in builds[a.old] if a.only in c]
    times = {(b, c): [] for b in builds for c in names}
    order = list(builds)
    for r in range(a.rounds + 1):  # round 0 warms up
        for c in names:
            for b in order if r % 2 else order[::-1]:
                f, calls = builds[b][c]
                t = _time(f, calls)
                if r:
                    times[b, c].append(t)
    print(f"{a.rounds} interleaved rounds; per call, min / median")
    print()
    print(f"| case | {a.old} | {a.new} | new/old (min) | new/old (median) |")
    print("|---|---:|---:|---:|---:|")
    for c in names:
        old, new = times[a.old, c], times[a.new, c]
        mo, mn = min(old), min(new)
        do, dn = statistics.median(old), statistics.median(new)
        cells = [c, f"{fmt(mo)} / {fmt(do)}", f"{fmt(mn)} / {fmt(dn)}"]
        cells += [f"{mn / mo:.3f}", f"{dn / do:.3f}"]
        print("| " + " | ".join(cells) + " |")
    # The two builds agree bit for bit on every case.
    for c in names:
        x, y = builds[a.old][c][0](), builds[a.new][c][0]()
        xs, ys = (x if isinstance(x, tuple) else (x,)), (y if isinstance(y, tuple) else (y,))
        same = all(np.asarray(u).tobytes() == np.asarray(v).tobytes() for u, v in zip(xs, ys))
        print(f"{c}: {'bit-identical' if same else 'RESULTS DIFFER'}")


if __name__ == "__main__":
    main()
