#!/usr/bin/env python
"""Two builds of the package timed on the shipped simulations, in alternating processes.

    python benches/compare_simulations.py OLD_ROOT NEW_ROOT [--processes 6]

OLD_ROOT and NEW_ROOT are directories holding a ``dangerfield`` package with
its ``_core`` built in (for instance ``python/`` of a worktree at each
commit, with the ``_core.abi3.so`` of ``maturin build --release`` there
copied beside ``__init__.py``). Each process imports one build, runs the Panda's
"circle" (the danger-field controller) and "crossing" (the three
controllers) once to warm up and then three times, and reports its fastest;
the processes alternate between the builds, so that whatever else the
machine runs weighs on both alike. The table gives the minimum and the
spread over the processes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

_RUN = r"""
import json, time
import dangerfield
from dangerfield import robots, simulation
panda = robots.load("panda")
cases = {"circle": dict(runs=("danger_control",)), "crossing": {}}
simulation.simulate("circle", panda, runs=("danger_control",), duration=0.5)
best = {}
for name, kw in cases.items():
    times = []
    for _ in range(3):
        t = time.perf_counter()
        simulation.simulate(name, panda, **kw)
        times.append(time.perf_counter() - t)
    best[name] = min(times)
print(json.dumps({"file": dangerfield.__file__, **best}))
"""


def run(root):
    env = dict(os.environ, PYTHONPATH=root, OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", _RUN], env=env, check=True, capture_output=True, text=True
    ).stdout
    res = json.loads(out.strip().splitlines()[-1])
    if not os.path.realpath(res.pop("file")).startswith(os.path.realpath(root)):
        raise SystemExit(f"{root}: dangerfield was imported from elsewhere")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--processes", type=int, default=6)
    a = ap.parse_args(argv)
    times = {a.old: [], a.new: []}
    for i in range(a.processes):
        for root in (a.old, a.new) if i % 2 else (a.new, a.old):
            times[root].append(run(root))
    print(f"{a.processes} processes per build; per simulation, min (and max)")
    print()
    print(f"| simulation | {a.old} | {a.new} | new/old (min) |")
    print("|---|---:|---:|---:|")
    for name in ("circle", "crossing"):
        old = [t[name] for t in times[a.old]]
        new = [t[name] for t in times[a.new]]
        cells = [f"{min(x) * 1e3:.0f} ms ({max(x) * 1e3:.0f} max)" for x in (old, new)]
        print(f"| {name} | {cells[0]} | {cells[1]} | {min(new) / min(old):.3f} |")


if __name__ == "__main__":
    main()
