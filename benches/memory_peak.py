#!/usr/bin/env python
"""Peak memory of one large field call, against the size of what it returns.

    python benches/memory_peak.py [--n 2000000] [--links 7] [--core MODULE]

Each function (cumulative_field, cumulative_field_gradient, danger_vector,
elementary_field) is called once on ``n`` points in a fresh subprocess, and
the table gives the growth of the resident set during that call (its
high-water mark, which sees the Rust allocations that tracemalloc does not)
next to the bytes of the returned arrays. In the child, before the call:

* the points are made in place (``rng.random(out=...)`` and in-place
  scaling), so no freed temporary of theirs is left in malloc's free lists
  for the call to reuse unseen;
* glibc's mmap threshold is fixed at 128 KiB (``MALLOC_MMAP_THRESHOLD_``), so
  every large block is its own mapping, counted when touched and returned to
  the system when freed, whatever came before;
* a small call starts the thread pool, and then the peak is reset
  (``/proc/self/clear_refs``, 5), so that the import's peak does not hide the
  call's.

``--core`` names another build of the extension to measure (for instance the
``_core`` module of an older commit, copied into a package of its own on
PYTHONPATH), so that two builds are compared with the same script.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
FUNCS = ["cumulative_field", "cumulative_field_gradient", "danger_vector", "elementary_field"]


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"no {field} in /proc/self/status")


def child(func: str, n: int, n_links: int, core: str) -> dict:
    import numpy as np

    sys.path.insert(0, str(HERE))
    import conftest as scene

    mod = importlib.import_module(core)
    f = getattr(mod, func)
    points = np.empty((n, 3))
    np.random.default_rng(0).random(out=points)
    points *= np.array([2.0, 2.0, 1.7])
    points += np.array([-0.8, -1.0, -0.2])
    r_a, v_a, r_b, v_b = (np.ascontiguousarray(a[:n_links]) for a in scene.robot_links())
    if func == "elementary_field":
        args = (r_a[0], v_a[0])
    else:
        args = (r_a, v_a, r_b, v_b)
    f(points[:100_000], *args)  # thread pool, lazy imports, first-touch of code
    with open("/proc/self/clear_refs", "w") as cr:
        cr.write("5")
    before = _status_kib("VmRSS")
    out = f(points, *args)
    peak = _status_kib("VmHWM")
    outs = out if isinstance(out, tuple) else (out,)
    return dict(
        func=func,
        n=n,
        links=n_links,
        peak_bytes=(peak - before) * 1024,
        output_bytes=sum(o.nbytes for o in outs),
    )


def run(func: str, n: int, n_links: int, core: str) -> dict:
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": str(128 * 1024)}
    cmd = [sys.executable, __file__, "--child", func, "--n", str(n), "--links", str(n_links)]
    cmd += ["--core", core]
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2_000_000, help="points per call")
    ap.add_argument("--links", type=int, default=7, help="links of the chain (1 to 7)")
    ap.add_argument("--core", default="dangerfield._core", help="the extension module to measure")
    ap.add_argument("--child", choices=FUNCS, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, a.n, a.links, a.core)))
        return
    print(f"{a.core}, {a.n:,} points x {a.links} links: growth of the resident set during one call")
    print()
    print("| function | output | peak growth | peak / output |")
    print("|---|---:|---:|---:|")
    for func in FUNCS:
        r = run(func, a.n, a.links, a.core)
        mib = 1024 * 1024
        print(
            f"| {func} | {r['output_bytes'] / mib:.1f} MiB | {r['peak_bytes'] / mib:.1f} MiB "
            f"| {r['peak_bytes'] / r['output_bytes']:.2f} |"
        )


if __name__ == "__main__":
    main()
