#!/usr/bin/env python
"""The field over the whole finite range, at length (issue 16; the bounded
version is tests/test_extreme_scales.py).

    python benches/fuzz_scales.py [--trials 50] [--seed 0]

Two checks per trial, each on 2,000 points against 3 random links:

- the scaling laws: positions × 2^a and speeds × 2^b for a in ±{0, 100, 200,
  500, 1000, 1020} and b in ±{0, 300, 1000, 1020} give the static part × 2^−a
  and the kinetic part × 2^(b−2a) (gradients a further 2^−a), to 1e-11 of each
  value (1e-9 of each gradient) wherever that is representable;
- coordinates and speeds log-uniform over 1e±300 with random signs: no NaN in
  the value, the gradient or the parts, and no negative value.

It prints the count of NaN and of values off the scaling law per (a, b), and
exits non-zero if any is not zero.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import dangerfield as df


def scaling(rng, counts):
    n, links = 2000, 3
    p = rng.uniform(-2, 2, (n, 3))
    ra, rb = rng.uniform(-1, 1, (links, 3)), rng.uniform(-1, 1, (links, 3))
    va, vb = rng.uniform(-1, 1, (links, 3)), rng.uniform(-1, 1, (links, 3))
    S, K = df.field_parts(p, ra, va, rb, vb)
    g = df.cumulative_field_gradient(p, ra, va, rb, vb)[1]
    gS = df.cumulative_field_gradient(p, ra, va, rb, vb, k2=0.0)[1]
    gK = g - gS
    steps = (0, 100, 200, 500, 1000, 1020)
    for a in sorted({s * x for s in (-1, 1) for x in steps}):
        for b in sorted({s * x for s in (-1, 1) for x in (0, 300, 1000, 1020)}):
            sa, sb = np.ldexp(1.0, a), np.ldexp(1.0, b)
            with np.errstate(all="ignore"):
                v = df.cumulative_field(p * sa, ra * sa, va * sb, rb * sa, vb * sb)
                gg = df.cumulative_field_gradient(p * sa, ra * sa, va * sb, rb * sa, vb * sb)[1]
                want = np.ldexp(S, -a) + np.ldexp(K, b - 2 * a)
                want_g = np.ldexp(gS, -2 * a) + np.ldexp(gK, b - 3 * a)
                ok = np.isfinite(want)
                bad = (np.abs(v - want) > 1e-11 * np.abs(want) + 1e-300)[ok].sum()
                ok_g = np.isfinite(want_g).all(axis=1)
                scale_g = np.abs(want_g).max(axis=1)
                bad_g = (np.abs(gg - want_g).max(axis=1) > 1e-9 * scale_g + 1e-300)[ok_g].sum()
            c = counts.setdefault((a, b), [0, 0, 0])
            c[0] += int(np.isnan(v).sum() + np.isnan(gg).any(axis=1).sum())
            c[1] += int(bad)
            c[2] += int(bad_g)


def wild(rng, counts):
    def draw(*shape):
        return rng.choice([-1.0, 1.0], size=shape) * 10.0 ** rng.uniform(-300, 300, size=shape)

    pts, links = draw(2000, 3), [draw(3, 3) for _ in range(4)]
    with np.errstate(all="ignore"):
        v, g = df.cumulative_field_gradient(pts, *links)
        S, K = df.field_parts(pts, *links)
    c = counts.setdefault("log-uniform 1e±300", [0, 0, 0])
    nans = [np.isnan(v), np.isnan(g[np.isfinite(v)]), np.isnan(S), np.isnan(K)]
    c[0] += int(sum(x.sum() for x in nans))
    c[1] += int((v < 0).sum() + (K < 0).sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    counts: dict = {}
    for _ in range(args.trials):
        scaling(rng, counts)
        wild(rng, counts)
    print(f"{args.trials} trials of 2,000 points; NaN / values off / gradients off:")
    failed = False
    for key, (nan, bad, bad_g) in counts.items():
        if nan or bad or bad_g:
            failed = True
            print(f"  {key}: {nan} / {bad} / {bad_g}")
    print("  none anywhere" if not failed else "")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
