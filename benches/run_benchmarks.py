#!/usr/bin/env python
"""Run the pytest benchmarks and print markdown tables (README-ready).

    python benches/run_benchmarks.py [extra pytest args]

1. Runs ``pytest benches/test_bench_field.py --benchmark-enable --benchmark-warmup=on
   --benchmark-json=…`` in a subprocess (the environment passed through, with
   OPENBLAS_NUM_THREADS=1 unless it is set: see ``run_pytest``) and prints one
   table: case, implementation, mean and minimum time, ns per link-point and
   the ratio vs dangerfield per link-point (so the 20-point quad run is
   extrapolated), from the minimum and from the mean (see ``timing_table``),
   followed by the targets by both.
2. Prints a non-timed accuracy table: the field of the 7-link scene at points
   1e-1, 1e-3 and 1e-6 link lengths from the interior of a link, from
   dangerfield, GL-16 and scipy quad, each against an mpmath reference
   (tanh-sinh, 30 digits, split at the foot of the point with a geometric
   cluster of split points around it, and where the speed is least).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import conftest as scene  # noqa: E402  (the benches' conftest: scene + peers)
import numpy as np  # noqa: E402

CASES = ["throughput 20000x7", "single call 1x7", "gradient vs value 20000x7"]
DF = "dangerfield.cumulative_field"


def fmt_time(s: float) -> str:
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def fmt_ns(ns: float) -> str:
    return f"{ns:,.0f}" if ns >= 100 else f"{ns:.1f}"


def run_pytest(extra) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.json"
        cmd = [
            sys.executable,
            "-m",
            "pytest",
            str(HERE / "test_bench_field.py"),
            "--benchmark-enable",
            # Every implementation warms up before it is timed (the peers'
            # pedantic runs have warmup_rounds=1; this does it for the rest).
            "--benchmark-warmup=on",
            f"--benchmark-json={path}",
            "-q",
            "-p",
            "no:cacheprovider",
            *extra,
        ]
        # One BLAS thread: numpy's and scipy's OpenBLAS pools spin-wait after
        # each call (GL-16's matvec, leggauss's eigenvalues), and on a 2-core
        # machine the spinning takes its share of the cores from dangerfield's
        # rayon threads while they are timed (≈ 12 % of the 20,000 × 7 mean
        # here). No implementation does BLAS work worth a thread: GL-16's one
        # BLAS call is a (140,000 × 16) matvec. OpenBLAS reads this when it
        # loads, so it is set for the subprocess; an explicit value wins.
        env = {**os.environ}
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        print(
            f"$ OPENBLAS_NUM_THREADS={env['OPENBLAS_NUM_THREADS']}", " ".join(cmd), file=sys.stderr
        )
        proc = subprocess.run(cmd, cwd=ROOT, env=env)
        if proc.returncode != 0:
            sys.exit(f"pytest failed with exit code {proc.returncode}")
        return json.loads(path.read_text())


def timing_table(data: dict):
    """The timings, and each implementation's ratio to dangerfield's per link-point.

    Ratios come from both statistics. The minimum over rounds is the cost of
    the code itself; the mean adds whatever else the machine ran meanwhile,
    which on a shared 2-core VM moves a mean by tens of percent between
    consecutive runs (every implementation's alike) while the minimum moves
    by about one percent.
    """
    rows = {}
    for b in data["benchmarks"]:
        info = b["extra_info"]
        if "link_points" not in info:
            continue
        rows.setdefault(info["case"], []).append(
            (info["implementation"], b["stats"]["mean"], b["stats"]["min"], info["link_points"])
        )
    print(
        "| case | implementation | mean time | min time | ns per link-point (min) "
        "| ratio vs dangerfield, min | (mean) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    ratios = {}
    for case in CASES:
        entries = rows.get(case, [])
        base = next(((m / lp, t / lp) for impl, m, t, lp in entries if impl == DF), None)
        for impl, mean, tmin, lp in sorted(entries, key=lambda e: e[2] / e[3]):
            r_mean = mean / lp / base[0] if base else float("nan")
            r_min = tmin / lp / base[1] if base else float("nan")
            ratios[(case, impl)] = (r_min, r_mean)
            print(
                f"| {case} | {impl} | {fmt_time(mean)} | {fmt_time(tmin)} "
                f"| {fmt_ns(tmin / lp * 1e9)} | {r_min:.2f}× | ({r_mean:.2f}×) |"
            )
    return rows, ratios


def targets(rows, ratios):
    def times(case, impl):
        return next(((m, t) for i, m, t, _ in rows.get(case, []) if i == impl), (float("nan"),) * 2)

    nan = (float("nan"), float("nan"))
    gl = "numpy Gauss-Legendre 16"
    nb = "numba Gauss-Legendre 16"
    thr = ratios.get((CASES[0], gl), nan)
    single = ratios.get((CASES[1], gl), nan)
    thr_nb = ratios.get((CASES[0], nb), nan)
    single_nb = ratios.get((CASES[1], nb), nan)
    single_mean, single_min = times(CASES[1], DF)
    grad = ratios.get((CASES[2], "dangerfield.cumulative_field_gradient"), nan)
    ratio1 = lambda x: f"{x:.1f}×"  # noqa: E731
    ratio2 = lambda x: f"{x:.2f}×"  # noqa: E731
    # (target, (by min, by mean), format, met)
    table = [
        ("throughput ≥ 3× numba GL-16 (20000×7)", thr_nb, ratio2, lambda x: x >= 3),
        ("single call ≥ 1.5× faster than numba GL-16 (1×7)", single_nb, ratio2, lambda x: x >= 1.5),
        ("throughput ≥ 50× GL-16 (20000×7)", thr, ratio1, lambda x: x >= 50),
        ("single call ≥ 15× faster than GL-16 (1×7)", single, ratio1, lambda x: x >= 15),
        ("single call ≈ 2 µs (1×7)", (single_min, single_mean), fmt_time, lambda x: x <= 2.5e-6),
        ("gradient ≤ 3× value cost (20000×7)", grad, ratio2, lambda x: x <= 3),
    ]
    ok = lambda x, met: "met" if met(x) else "NOT met"  # noqa: E731
    print()
    print("| target | by min | | (by mean) | |")
    print("|---|---:|---|---:|---|")
    for label, (by_min, by_mean), fmt, met in table:
        print(
            f"| {label} | {fmt(by_min)} | {ok(by_min, met)} "
            f"| ({fmt(by_mean)}) | ({ok(by_mean, met)}) |"
        )


# --------------------------------------------------------------------------
# accuracy (not timed)
# --------------------------------------------------------------------------


def mp_reference(point, r_a, v_a, r_b, v_b, k1=1.0, k2=1.0, gamma=1.0, dps=30):
    """CDF(point) of eq. (9)/(12) by mpmath tanh-sinh quadrature of eq. (11)."""
    import mpmath
    from mpmath import mp, mpf

    with mp.workdps(dps):
        r = [mpf(float(c)) for c in point]
        total = mpf(0)
        for ra, va, rb, vb in zip(r_a, v_a, r_b, v_b):
            ra, va, rb, vb = ([mpf(float(c)) for c in a] for a in (ra, va, rb, vb))
            e = [b - a for a, b in zip(ra, rb)]
            w = [b - a for a, b in zip(va, vb)]
            ee = sum(x * x for x in e)
            d0 = [p - a for p, a in zip(r, ra)]
            t0 = min(max(sum(x * y for x, y in zip(d0, e)) / ee, mpf(0)), mpf(1))
            foot = [a + t0 * x for a, x in zip(ra, e)]
            dist = mpmath.sqrt(sum((p - f) ** 2 for p, f in zip(r, foot))) / mpmath.sqrt(ee)
            cuts = {mpf(0), mpf(1), t0}
            step = max(dist, mpf("1e-20"))
            while step < 1:
                cuts.update({t0 - step, t0 + step})
                step *= 8
            ww = sum(x * x for x in w)
            if ww > 0:
                cuts.add(-sum(x * y for x, y in zip(va, w)) / ww)
            cuts = sorted(c for c in cuts if 0 <= c <= 1)

            def f(t, ra=ra, e=e, va=va, w=w):
                x = [p - a - t * y for p, a, y in zip(r, ra, e)]
                v = [a + t * y for a, y in zip(va, w)]
                rho2 = sum(c * c for c in x)
                rho = mpmath.sqrt(rho2)
                speed = mpmath.sqrt(sum(c * c for c in v))
                xv = sum(a * b for a, b in zip(x, v))
                return k1 / rho + k2 * (gamma * speed + xv / rho) / rho2

            total += mpmath.quad(f, cuts)
        return total


def accuracy_table():
    from mpmath import mpf

    import dangerfield as df

    r_a, v_a, r_b, v_b = scene.robot_links()
    k = 3  # the fourth link
    e = r_b[k] - r_a[k]
    length = float(np.linalg.norm(e))
    n = np.cross(e, [0.0, 0.0, 1.0])
    n /= np.linalg.norm(n)
    print()
    print(
        f"Accuracy: CDF of the 7-link scene at r = r_a + 0.4 (r_b − r_a) + d·L·n̂ on link {k + 1} "
        f"(L = {length:.3f} m), relative error against mpmath (30 digits)."
    )
    print()
    print(
        "| d (link lengths) | CDF (mpmath) | dangerfield | numba GL-16 (fastmath) | GL-16 "
        "| scipy quad (defaults) |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for d in (1e-1, 1e-3, 1e-6):
        p = r_a[k] + 0.4 * e + d * length * n
        ref = mp_reference(p, r_a, v_a, r_b, v_b, **scene.PARAMS)

        def err(x, ref=ref):
            return float(abs(mpf(float(x)) - ref) / abs(ref))

        vals = [
            df.cumulative_field(p, r_a, v_a, r_b, v_b, **scene.PARAMS),
            scene.numba_single(p, r_a, v_a, r_b, v_b, **scene.PARAMS)[0]
            if scene.numba_single is not None
            else float("nan"),
            scene.gl_field(p, r_a, v_a, r_b, v_b, **scene.PARAMS)[0],
        ]
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # quad's IntegrationWarning next to the link
            vals.append(scene.quad_field(p, r_a, v_a, r_b, v_b, **scene.PARAMS)[0])
        print(
            f"| {d:.0e} | {float(ref):.12e} | " + " | ".join(f"{err(v):.1e}" for v in vals) + " |"
        )


def main(argv):
    data = run_pytest(argv)
    info = data.get("machine_info", {})
    print()
    print(
        f"Machine: {info.get('cpu', {}).get('brand_raw', platform.processor())}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.2f} after the run; "
        f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}."
    )
    print()
    rows, ratios = timing_table(data)
    targets(rows, ratios)
    accuracy_table()


if __name__ == "__main__":
    main(sys.argv[1:])
