"""Figures of a planned path beside its length-optimal baseline.

Each function takes :class:`dangerfield.planning.PlanResult` objects (the
danger-aware path and the baseline) and returns a matplotlib ``Figure`` on
the Agg canvas (never pyplot); ``dangerfield plan`` saves them
(:func:`dangerfield.planning.write_outputs`):

* :func:`danger`: the danger at the obstacles along both paths against time,
  the kinetic part shaded, and the distance to the obstacles;
* :func:`snapshots`: postures along both paths, side by side, with the
  obstacles (capsules and spheres drawn as surfaces) and the tool point's
  path.
"""

from __future__ import annotations

import numpy as np

__all__ = ["danger", "snapshots"]

#: Colours and labels of the two paths.
STYLE = {
    "danger": ("tab:blue", "danger-aware"),
    "length": ("0.35", "length-optimal (baseline)"),
}


def _figure(figsize, dpi=120):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def danger(result, baseline):
    """The danger along both paths (top) and their least distance to the obstacles (bottom)."""
    fig = _figure((7.5, 5.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    for res, key in ((result, "danger"), (baseline, "length")):
        colour, label = STYLE[key]
        top.plot(
            res.t,
            res.danger,
            color=colour,
            lw=1.6,
            label=f"{label}: peak {res.peak_danger:.3g}, ∫ {res.integrated_danger:.3g}",
        )
        top.fill_between(res.t, res.static, res.danger, color=colour, alpha=0.15, lw=0)
        bottom.plot(res.t, 1e3 * res.distance, color=colour, lw=1.4, label=label)
    top.set_ylabel("danger at the obstacles")
    top.set_title(
        f"{result.planner}, seed {result.seed}, {result.speed:g} rad/s: danger "
        "(shaded: its kinetic part)",
        fontsize=9,
    )
    top.legend(fontsize=8, loc="upper right")
    top.grid(alpha=0.3)
    bottom.set_ylabel("least distance [mm]")
    bottom.set_xlabel("t [s]")
    bottom.set_ylim(bottom=0)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _surface(ax, a, b, r, colour, alpha):
    """A capsule (a sphere when a == b) as a surface of revolution."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    w = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    phi = np.linspace(0.0, 2.0 * np.pi, 24)
    # Meridian: a half circle around a, the cylinder, a half circle around b.
    th = np.linspace(-np.pi / 2, np.pi / 2, 9)
    z = np.concatenate([r * np.sin(th[:5]), length + r * np.sin(th[4:])])
    rho = np.concatenate([r * np.cos(th[:5]), r * np.cos(th[4:])])
    ring = np.cos(phi)[None, :, None] * u + np.sin(phi)[None, :, None] * v  # (1, P, 3)
    pts = a + z[:, None, None] * w + rho[:, None, None] * ring
    ax.plot_surface(
        pts[..., 0], pts[..., 1], pts[..., 2], color=colour, alpha=alpha, lw=0, shade=True
    )


def _obstacles(ax, rows, colour, alpha=0.45):
    for row in rows:
        a, b, r = row[0:3], row[6:9], float(row[12])
        if r > 0:
            _surface(ax, a, b, r, colour, alpha)
        else:
            ax.plot(*np.column_stack([a, b]), "-o", color=colour, ms=3)


def _limits(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.1) * 1.05
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.set_zlabel("z [m]", fontsize=7)
    ax.tick_params(labelsize=6)


def snapshots(result, baseline, robot, obstacles, n_snapshots: int = 7):
    """Postures along both paths with the obstacles.

    Each panel shows the chain at ``n_snapshots`` evenly spaced times (the
    first blue, the last red, the posture of the peak danger orange), the
    tool point's path, and the obstacles where they are at t = 0 (and, if
    they move, at the end of the path, lighter).
    """
    fig = _figure((11.0, 5.2))
    everything = []
    for i, (res, key) in enumerate(((result, "danger"), (baseline, "length"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        colour, label = STYLE[key]
        idx = np.unique(np.linspace(0, len(res.t) - 1, n_snapshots).round().astype(int))
        k_peak = int(np.argmax(res.danger))
        chains = [robot.segment_points(res.q[k]) for k in idx]
        for pts in chains[1:-1]:
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color="0.55", lw=1.0)
        peak = robot.segment_points(res.q[k_peak])
        for pts, c, name in (
            (chains[0], "tab:blue", "start"),
            (chains[-1], "tab:red", "goal"),
            (peak, "tab:orange", f"peak danger (t = {res.t[k_peak]:.2f} s)"),
        ):
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=c, lw=2.2, ms=3, label=name)
        tool = np.array([robot.tool_point(q) for q in res.q[:: max(1, len(res.q) // 200)]])
        ax.plot(tool[:, 0], tool[:, 1], tool[:, 2], ":", color=colour, lw=1.5, label="tool point")
        _obstacles(ax, obstacles.rows, "tab:olive")
        if np.any(obstacles.va != 0) or np.any(obstacles.vb != 0):
            _obstacles(ax, obstacles.moved(res.duration).rows, "tab:green", alpha=0.2)
        everything.append(np.vstack(chains + [peak, obstacles.a, obstacles.b]))
        ax.view_init(elev=25, azim=-35)
        ax.legend(loc="upper left", fontsize=6)
        ax.set_title(
            f"{label}: length {res.length:.2f} rad, peak danger {res.peak_danger:.3g}",
            fontsize=8,
        )
    pts = np.vstack(everything)
    for ax in fig.axes:
        _limits(ax, pts)
    fig.suptitle(f"{robot.name}: {result.planner}, seed {result.seed}", fontsize=9)
    fig.tight_layout()
    return fig
