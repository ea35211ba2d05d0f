#!/usr/bin/env python
"""Two builds of the extension compared bit for bit over random scenes.

    python benches/compare_bits.py OLD [NEW] [--scenes 600] [--seed 1]

OLD and NEW name importable ``_core`` modules, as for compare_builds.py (NEW
defaults to ``dangerfield._core``). A change meant to leave every result as
it was (a refactor, a codegen change) must print ``0 differ``: the scenes
cover every regime the kernel tells apart (links at rest, turning,
translating, of zero length, with a speed vanishing inside the link; points
on a link, at its ends, near and far), scales from 1e-150 to 1e150, and
batches of every size the lanes split differently (1, 2, 3, 7, 40, 300
points, a (3,) point too), for the value, the gradient, the danger vector
and the state batches.
"""

from __future__ import annotations

import argparse
import importlib
import sys

import numpy as np

SIZES = (1, 2, 3, 7, 40, 300)


def _links(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    ra = rng.normal(size=(n, 3))
    rb = ra + rng.normal(size=(n, 3)) * rng.choice([0.0, 1e-9, 0.3, 1.0], size=(n, 1))
    kind = rng.integers(0, 5, size=n)
    va = np.zeros((n, 3))
    vb = np.zeros((n, 3))
    for i, k in enumerate(kind):
        if k == 1:  # turning about a point
            w, c = rng.normal(size=3), rng.normal(size=3)
            va[i], vb[i] = np.cross(w, ra[i] - c), np.cross(w, rb[i] - c)
        elif k == 2:  # translating
            va[i] = vb[i] = rng.normal(size=3)
        elif k == 3:  # speed vanishing inside the link
            v = rng.normal(size=3)
            va[i], vb[i] = v, -rng.uniform(0.1, 2.0) * v
        elif k == 4:  # any
            va[i], vb[i] = rng.normal(size=3), rng.normal(size=3)
    return ra, va, rb, vb


def _points(rng: np.random.Generator, links, n: int) -> np.ndarray:
    ra, _, rb, _ = links
    j = rng.integers(0, len(ra), size=n)
    t = rng.choice([0.0, 1.0, rng.uniform()], size=n)
    on = ra[j] + t[:, None] * (rb[j] - ra[j])
    off = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-6, np.log10(50), size=(n, 1))
    keep = rng.uniform(size=(n, 1)) < 0.1
    return np.where(keep, on, on + off)


def scenes(n_scenes: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n_scenes):
        links = _links(rng, int(rng.integers(1, 9)))
        points = _points(rng, links, int(rng.choice(SIZES)))
        s = 10.0 ** rng.choice([-150, -20, 0, 0, 0, 20, 150])
        kw = dict(k1=rng.uniform(0.1, 2), k2=rng.uniform(0.1, 2), gamma=rng.uniform(1.0, 3.0))
        yield points * s, tuple(a * s for a in links), kw


def results(core, points, links, kw):
    out = [
        core.cumulative_field(points, *links, **kw),
        *core.cumulative_field_gradient(points, *links, **kw),
        core.danger_vector(points, *links, **kw),
        core.cumulative_field(points[0], *links, **kw),
    ]
    states = (np.stack([points, points[::-1]]), *(np.stack([a, a[::-1]]) for a in links))
    out.append(core.cumulative_field_states(*states, **kw))
    out.extend(core.cumulative_field_gradient_states(*states, **kw))
    out.append(core.danger_vector_states(*states, **kw))
    return [np.asarray(a, dtype=np.float64) for a in out]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old")
    ap.add_argument("new", nargs="?", default="dangerfield._core")
    ap.add_argument("--scenes", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    old, new = importlib.import_module(a.old), importlib.import_module(a.new)
    values = differ = 0
    with np.errstate(all="ignore"):
        for points, links, kw in scenes(a.scenes, a.seed):
            for x, y in zip(results(old, points, links, kw), results(new, points, links, kw)):
                values += x.size
                if x.shape != y.shape:
                    differ += x.size
                else:
                    differ += int((x.view(np.int64) != y.view(np.int64)).sum())
    print(f"{values:,} values over {a.scenes} scenes: {differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
