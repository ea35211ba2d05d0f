"""Figures of a simulation (:class:`dangerfield.simulation.SimulationResult`).

Each function takes the result and the robot and returns a matplotlib
``Figure`` (on the Agg canvas, never pyplot); :func:`dangerfield.report.write_outputs`
saves them. In the manner of the paper's Figs. 4–7:

* :func:`snapshots`: postures of the primary run and the obstacles (spheres,
  capsules) at several times;
* :func:`danger`: the danger at the obstacles against Δ for every run, split
  into its static part (k1 term) and kinetic part (k2 terms);
* :func:`switch`: the switch m and the speed scale s of every run;
* :func:`distance`: the distance between the obstacles and the robot's link
  capsules;
* :func:`tool_point`: the tool point's coordinates against their target;
* :func:`animation`: the primary run as a GIF.
"""

from __future__ import annotations

import numpy as np

__all__ = ["animation", "danger", "distance", "snapshots", "switch", "tool_point"]

_STYLE = {
    "danger_control": ("tab:blue", "danger field control"),
    "paper": ("tab:blue", "danger field control (eqs. 17–19)"),
    "speed_scaling": ("tab:green", "danger field + speed scaling"),
    "baseline": ("0.4", "task only (baseline)"),
}


def _figure(figsize, dpi=120):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _style(name):
    return _STYLE.get(name, ("tab:purple", name))


def _title(result) -> str:
    s = result.summary
    th = s["threshold"]
    th = f"{th:g}" if isinstance(th, (int, float)) else str(th)
    return (
        f"{result.robot}, {result.scenario}: Δ = {th}, k1 = {s['k1']:g}, "
        f"k2 = {s['k2']:g}, γ = {s['gamma']:g}, k_F = {s['k_F']:g}"
    )


def _threshold(result) -> float:
    th = result.summary["threshold"]
    return float(np.min(th)) if not isinstance(th, (int, float)) else float(th)


def _capsule(ax, a, b, r, colour, n=12):
    """A capsule (or sphere, a == b) as a wireframe."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    e = b - a
    length = float(np.linalg.norm(e))
    w = e / length if length > 0 else np.array([0.0, 0.0, 1.0])
    u = np.cross(w, [1.0, 0.0, 0.0])
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(w, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    phi = np.linspace(0, 2 * np.pi, n)
    # two hemispheres and the cylinder between them, as latitude circles
    rings = []
    for th in np.linspace(-np.pi / 2, np.pi / 2, 7):
        base = a if th < 0 else b
        rr, zz = r * np.cos(th), r * np.sin(th)
        rings.append(base + zz * w + rr * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v))
    for ring in rings:
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=colour, lw=0.5, alpha=0.6)
    for k in range(0, n, 3):
        line = np.array([ring[k] for ring in rings])
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color=colour, lw=0.5, alpha=0.6)


def _draw_obstacles(ax, rows, colour):
    for row in rows:
        a, b, r = row[0:3], row[6:9], float(row[12])
        if r > 0:
            _capsule(ax, a, b, r, colour)
        else:
            ax.plot(*np.column_stack([a, b]), "-o", color=colour, ms=3)


def _box(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.1) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    z0 = max(centre[2] - half, lo[2] - 0.05)
    ax.set_zlim(z0, z0 + 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def snapshots(result, robot, n_snapshots: int = 8):
    """Figs. 4 and 6: the primary run's chain at several times and the obstacles.

    The initial and final postures are labelled q(0), q(t_f); the grey
    postures are evenly spaced in time, plus the time of the largest danger.
    The obstacles are drawn at t = 0 (light), at the time of the largest
    danger and at t_f; a sphere's path is drawn dashed.
    """
    run = result.run
    fig = _figure((7.0, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    K = len(result.t) - 1
    k_peak = int(np.argmax(np.nan_to_num(run.max_danger, posinf=1e300)))
    idx = np.unique(np.append(np.linspace(0, K, n_snapshots).round().astype(int), k_peak))
    chains = [robot.segment_points(run.q[k]) for k in idx]
    for pts in chains[1:-1]:
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color="0.6", lw=1.0, alpha=0.8)
    for pts, colour, label in ((chains[0], "tab:blue", "q(0)"), (chains[-1], "tab:red", "q(t_f)")):
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=colour, lw=2.5, ms=3.5, label=label)
    base = chains[0][0]
    ax.plot([base[0]], [base[1]], [base[2]], "ks", ms=7)
    obs = result.obstacles
    point_like = np.all(obs[:, :, 0:3] == obs[:, :, 6:9], axis=2).all(axis=0)
    for j in np.flatnonzero(point_like):
        c = obs[:, j, 0:3]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], "--", color="tab:green", lw=1.2)
    _draw_obstacles(ax, obs[0], "tab:olive")
    _draw_obstacles(ax, obs[k_peak], "tab:orange")
    if k_peak != K:
        _draw_obstacles(ax, obs[K], "tab:green")
    xd = run.x_desired
    ax.plot(xd[:, 0], xd[:, 1], xd[:, 2], ":", color="k", lw=1.0, label="tool point target")
    ax.plot(
        run.ee[:, 0],
        run.ee[:, 1],
        run.ee[:, 2],
        "-",
        color="tab:purple",
        lw=0.8,
        label="tool point",
    )
    _box(ax, np.vstack(chains + [obs[:, :, 0:3].reshape(-1, 3), obs[:, :, 6:9].reshape(-1, 3)]))
    ax.view_init(elev=22, azim=-60)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(
        f"{result.robot}, {result.scenario} ({run.name}): obstacles at t = 0 (olive), at the "
        f"peak danger t = {result.t[k_peak]:.2f} s (orange), t_f (green)",
        fontsize=8,
    )
    return fig


def danger(result, robot=None):
    """Figs. 5 and 7 (top): the danger of every run against Δ, and its split."""
    fig = _figure((8.0, 6.0))
    axes = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=[1.3, 1]))
    t = result.t
    th = _threshold(result)
    top = th * 1.6
    for name, run in result.runs.items():
        colour, label = _style(name)
        D = run.max_danger
        ls = "--" if name == "baseline" else "-"
        axes[0].plot(t, np.minimum(D, top * 2), ls, color=colour, lw=1.6, label=label)
        j = np.argmax(np.nan_to_num(run.danger, posinf=1e300), axis=1)
        rows = np.arange(len(t))
        axes[1].plot(t, run.static[rows, j], ls, color=colour, lw=1.2)
        axes[1].plot(t, run.kinetic[rows, j], ls, color=colour, lw=1.2, alpha=0.55)
    axes[0].axhline(th, color="tab:red", lw=1.2, ls=":", label=f"Δ = {th:g}")
    axes[0].set_ylim(0, top)
    axes[0].set_ylabel("danger at the obstacle")
    axes[0].legend(loc="upper right", fontsize=7)
    axes[0].grid(alpha=0.3)
    axes[1].set_ylabel("static (dark), kinetic (light)")
    axes[1].set_xlabel("t [s]")
    axes[1].set_ylim(
        bottom=min(0.0, float(np.nanmin([r.kinetic.min(initial=0) for r in result.runs.values()])))
    )
    axes[1].grid(alpha=0.3)
    axes[0].set_title(_title(result), fontsize=9)
    fig.tight_layout()
    return fig


def switch(result, robot=None):
    """The switch m of eq. (17) and the speed scale s of every run."""
    fig = _figure((8.0, 4.0))
    axes = fig.subplots(2, 1, sharex=True)
    for name, run in result.runs.items():
        if name == "baseline":
            continue
        colour, label = _style(name)
        axes[0].plot(result.t, run.m, "-", color=colour, lw=1.2, label=label)
        axes[1].plot(result.t, run.s, "-", color=colour, lw=1.2, label=label)
    for ax, name in zip(axes, ("m", "speed scale s")):
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.5, color="0.5", lw=0.6, ls=":")
    axes[0].legend(loc="lower left", fontsize=7)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"{result.robot}, {result.scenario}: switch and speed scale", fontsize=9)
    fig.tight_layout()
    return fig


def distance(result, robot=None):
    """Distance between the obstacles and the robot's link capsules (≤ 0: contact)."""
    fig = _figure((8.0, 3.2))
    ax = fig.add_subplot(1, 1, 1)
    for name, run in result.runs.items():
        colour, label = _style(name)
        ls = "--" if name == "baseline" else "-"
        ax.plot(result.t, run.distance.min(axis=1) * 1e3, ls, color=colour, lw=1.3, label=label)
    ax.axhline(0.0, color="tab:red", lw=1.0, ls=":", label="contact")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [mm]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{result.robot}, {result.scenario}: obstacles to the robot's links", fontsize=9)
    fig.tight_layout()
    return fig


def tool_point(result, robot=None):
    """Fig. 7 (bottom): the tool point's coordinates and their target."""
    fig = _figure((8.0, 6.0))
    t = result.t
    axes = fig.subplots(3, 1, sharex=True)
    for name, run in result.runs.items():
        colour, label = _style(name)
        ls = "--" if name == "baseline" else "-"
        for i, ax in enumerate(axes):
            ax.plot(t, run.ee[:, i], ls, color=colour, lw=1.2, label=label)
    primary = result.run
    for i, (ax, c) in enumerate(zip(axes, "xyz")):
        ax.plot(t, primary.x_desired[:, i], ":", color="k", lw=0.9, label="target (primary)")
        ax.set_ylabel(f"{c}_ee [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=2, frameon=False)
    axes[2].set_xlabel("t [s]")
    s = result.summary
    fig.suptitle(
        f"{result.robot}, {result.scenario}: tool point (primary run: max error "
        f"{s['max_ee_error'] * 1e3:.3g} mm, final {s['final_ee_error'] * 1e3:.3g} mm)",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def animation(result, robot, path, *, fps: int = 20, width: float = 6.0):
    """The primary run as a GIF at ``path`` (``fps`` frames per second of sim time)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    run = result.run
    fig = _figure((width, width))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    step = max(1, int(round(1.0 / (fps * (result.t[1] - result.t[0])))))
    frames = list(range(0, len(result.t), step))
    chains = [robot.segment_points(run.q[k]) for k in frames]
    box = np.vstack(chains + [result.obstacles[:, :, 0:3].reshape(-1, 3)])

    def draw(i):
        ax.cla()
        k = frames[i]
        pts = chains[i]
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color="tab:blue", lw=2.5, ms=3)
        _draw_obstacles(ax, result.obstacles[k], "tab:orange")
        _box(ax, box)
        ax.view_init(elev=22, azim=-60)
        ax.set_title(
            f"{result.robot} {result.scenario} ({run.name}) t = {result.t[k]:.2f} s, "
            f"danger {run.max_danger[k]:.3g}, m = {run.m[k]:.2f}, s = {run.s[k]:.2f}",
            fontsize=8,
        )
        return []

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
