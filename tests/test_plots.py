"""Pictures (``dangerfield.plots`` and ``dangerfield plot ...``).

What a picture draws is checked against the core: every figure keeps its
grids (``fig.field_grids``, the core's values) and the arrays it handed to
``contourf`` (``fig.field_drawn``); sampled grid points are recomputed here
with :func:`dangerfield.cumulative_field` / :func:`elementary_field` from the
grid's own coordinates. Files are checked for their pixel size (figure size
× dpi) and, for the GIF, its frame count.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from dangerfield import cli, cumulative_field, danger_vector, elementary_field, plots, robots


@pytest.fixture(scope="module")
def puma():
    return robots.load("puma560")


def _sample(shape, n=25, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)


def _grid_point(grid, i, j):
    """The world point of grid pixel (i, j), rebuilt from the grid's axes and plane."""
    p = np.empty(3)
    iu, iv, inorm = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}[grid.plane]
    p[iu], p[iv], p[inorm] = grid.u[j], grid.v[i], grid.offset
    return p


def _check_drawn(fig):
    """The drawn arrays are the grids clipped to the levels: finite, positive."""
    lo, hi = fig.field_levels[0], fig.field_levels[-1]
    assert 0 < lo < hi and np.isfinite(hi)
    assert len(fig.field_grids) == len(fig.field_drawn) > 0
    for grid, drawn in zip(fig.field_grids, fig.field_drawn):
        assert drawn.shape == grid.values.shape == (grid.v.size, grid.u.size)
        assert np.all(np.isfinite(drawn)) and np.all(drawn > 0)
        np.testing.assert_array_equal(drawn, np.clip(grid.values, lo, hi))


def _png_size(path):
    assert path.stat().st_size > 0
    with Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


# ---------------------------------------------------------------- CLI files


def test_cli_point_png(tmp_path, capsys):
    out = tmp_path / "point.png"
    assert cli.main(["plot", "point", "--out", str(out), "--resolution", "60"]) == 0
    assert _png_size(out) == (1300, 380)
    assert "wrote" in capsys.readouterr().out


def test_cli_planar_png_and_gif(tmp_path, capsys):
    png, gif = tmp_path / "planar.png", tmp_path / "planar.gif"
    argv = [
        "plot",
        "planar",
        "--out",
        str(png),
        "--gif",
        str(gif),
        "--frames",
        "6",
        "--resolution",
        "50",
        "--gif-resolution",
        "40",
        "--no-progress",
    ]
    assert cli.main(argv) == 0
    assert _png_size(png) == (1300, 380)
    assert gif.stat().st_size > 0
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.size == (400, 352)
        assert im.n_frames == 6
    capsys.readouterr()


@pytest.mark.parametrize("planes, size", [("xz,xy", (1200, 500)), ("yz", (650, 500))])
def test_cli_robot_png(tmp_path, capsys, planes, size):
    out = tmp_path / "robot.png"
    argv = [
        "plot",
        "robot",
        "--robot",
        "puma560",
        "--planes",
        planes,
        "--resolution",
        "60",
        "--arrows",
        "5",
        "--q=0,0.5,-2.5,0,0.5,0",
        "--dq=0.3,-0.2,0.5,0,0.1,0",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    assert _png_size(out) == size
    capsys.readouterr()


def test_cli_dpi_scales_the_image(tmp_path, capsys):
    out = tmp_path / "p.png"
    assert cli.main(["plot", "point", "--out", str(out), "--resolution", "40", "--dpi", "50"]) == 0
    assert _png_size(out) == (650, 190)
    capsys.readouterr()


# ---------------------------------------------------------------- the data drawn


def test_point_field_grid_is_the_core(capsys):
    speeds = (0.0, 0.5, 2.0)
    fig = plots.plot_point_field(speeds, resolution=41, k1=0.7, k2=1.3, gamma=1.5)
    assert len(fig.field_grids) == 3
    _check_drawn(fig)
    for s, grid in zip(speeds, fig.field_grids):
        ii, jj = _sample(grid.values.shape)
        pts = np.array([_grid_point(grid, i, j) for i, j in zip(ii, jj)])
        np.testing.assert_array_equal(grid.points[ii, jj], pts)
        want = elementary_field(pts, np.zeros(3), [s, 0.0, 0.0], k1=0.7, k2=1.3, gamma=1.5)
        np.testing.assert_allclose(grid.values[ii, jj], want, rtol=1e-14)
    # Labels: units on the colour bar, parameters in the title.
    assert "k₁ = 0.7, k₂ = 1.3, γ = 1.5" in fig.get_suptitle()
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert any("k₁·m⁻¹" in lab and "s⁻¹" in lab for lab in labels)


def test_point_field_is_egg_shaped():
    """At rest the isolines are circles; moving, the field is larger ahead than behind."""
    grid0 = plots.point_field_grid(0.0, resolution=81)
    grid2 = plots.point_field_grid(2.0, resolution=81)
    c = 40  # the origin is pixel (40, 40): linspace(-1, 1, 81) holds 0 exactly
    assert grid0.u[c] == 0.0 and grid0.v[c] == 0.0
    ahead, behind, side = grid2.values[c, c + 20], grid2.values[c, c - 20], grid2.values[c + 20, c]
    assert ahead > side > behind
    assert grid0.values[c, c + 20] == pytest.approx(grid0.values[c + 20, c], rel=1e-14)


def test_singular_points_are_clipped():
    """A grid point on the source is +inf in the grid, the top colour in the drawing."""
    fig = plots.plot_point_field((0.0, 1.0), resolution=5)
    for grid, drawn in zip(fig.field_grids, fig.field_drawn):
        assert np.isposinf(grid.values[2, 2])
        assert drawn[2, 2] == fig.field_levels[-1]
    _check_drawn(fig)


def _planar_segments(t, lengths, q0, alpha):
    """Planar 2R kinematics written out independently of plots.py."""
    q = np.asarray(q0) + 0.5 * np.asarray(alpha) * t * t
    dq = np.asarray(alpha) * t

    def chain(q):
        e = lengths[0] * np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        tip = e + lengths[1] * np.array([math.cos(q[0] + q[1]), math.sin(q[0] + q[1]), 0.0])
        return np.array([np.zeros(3), e, tip])

    h = 1e-6
    pts = chain(q)
    vel = (chain(q + h * dq) - chain(q - h * dq)) / (2 * h)  # d/dt along the motion
    return pts[:-1], vel[:-1], pts[1:], vel[1:]


def test_planar_arm_grid_is_the_core():
    times = (0.0, 0.7, 1.5)
    lengths, q0, alpha = (1.0, 0.8), (0.2, 0.5), (1.0, 0.6)
    fig = plots.plot_planar_arm(
        times, lengths=lengths, q0=q0, alpha=alpha, resolution=45, k2=2.0, gamma=1.2
    )
    _check_drawn(fig)
    for t, grid in zip(times, fig.field_grids):
        segs = _planar_segments(t, lengths, q0, alpha)
        for mine, theirs in zip(
            plots.planar_arm_segments(*plots.planar_arm_state(t, q0=q0, alpha=alpha), lengths), segs
        ):
            np.testing.assert_allclose(mine, theirs, atol=1e-8)
        ii, jj = _sample(grid.values.shape, seed=int(10 * t))
        pts = np.array([_grid_point(grid, i, j) for i, j in zip(ii, jj)])
        want = cumulative_field(
            pts,
            *plots.planar_arm_segments(*plots.planar_arm_state(t, q0=q0, alpha=alpha), lengths),
            k2=2.0,
            gamma=1.2,
        )
        np.testing.assert_allclose(grid.values[ii, jj], want, rtol=1e-14)
    # Both joints accelerate counterclockwise: the tip's angular momentum about the base is > 0.
    r_a, v_a, r_b, v_b = plots.planar_arm_segments(*plots.planar_arm_state(1.0))
    assert np.cross(r_b[1], v_b[1])[2] > 0 and np.cross(r_b[0], v_b[0])[2] > 0


def test_robot_grid_and_danger_vectors_are_the_core(puma):
    q = np.array([0.3, 0.6, -2.6, 0.2, 0.7, 0.0])
    dq = np.array([0.5, -0.4, 0.8, 0.1, 0.3, 0.2])
    fig = plots.plot_robot_field(
        puma, q, dq, planes="xz,yz", resolution=50, arrows=6, k1=1.5, gamma=2.0
    )
    _check_drawn(fig)
    assert [g.plane for g in fig.field_grids] == ["xz", "yz"]
    for grid, (apts, avec) in zip(fig.field_grids, fig.danger_vectors):
        ii, jj = _sample(grid.values.shape)
        pts = np.array([_grid_point(grid, i, j) for i, j in zip(ii, jj)])
        np.testing.assert_allclose(
            grid.values[ii, jj], puma.field(q, dq, pts, k1=1.5, gamma=2.0), rtol=1e-14
        )
        assert apts.shape == avec.shape == (36, 3)
        np.testing.assert_allclose(
            avec, danger_vector(apts, *puma.segments(q, dq), k1=1.5, gamma=2.0), rtol=1e-14
        )
        # the arrows lie in the plane of the grid
        np.testing.assert_array_equal(apts[:, {"xz": 1, "yz": 0}[grid.plane]], grid.offset)
    # The default plane passes through the chain's centroid; `through` moves it.
    centroid = puma.segment_points(q).mean(axis=0)
    assert fig.field_grids[0].offset == pytest.approx(centroid[1])
    g = plots.robot_field_grid(puma, q, dq, plane="xy", through=(0, 0, 0.5), resolution=10)
    assert g.offset == 0.5 and np.all(g.points[..., 2] == 0.5)


class _SevenLinks:
    """A stand-in robot: 7 moving links, only ``segments`` is needed by the grid."""

    def segments(self, q, dq):
        t = np.linspace(0.0, 1.0, 8)
        pts = np.column_stack([0.6 * np.cos(3 * t), 0.6 * np.sin(3 * t), t])
        vel = np.column_stack([-np.sin(3 * t), np.cos(3 * t), 0.2 * t])
        return pts[:-1], vel[:-1], pts[1:], vel[1:]


def test_400x400_grid_for_7_links_is_fast():
    robot = _SevenLinks()
    best = min(
        plots.robot_field_grid(robot, None, None, plane="xz", resolution=400).field_time
        for _ in range(3)
    )
    assert best < 1.0


def test_gif_frames_and_progress_bar(tmp_path, capsys):
    path = tmp_path / "arm.gif"
    fig = plots.planar_arm_gif(path, frames=4, resolution=30, progress=True, t_max=1.0)
    err = capsys.readouterr().err
    assert "4/4" in err and "frame" in err
    with Image.open(path) as im:
        assert im.n_frames == 4 and im.size == (400, 352)
    assert len(fig.field_grids) == 4
    _check_drawn(fig)
    # the last frame is the state at t_max
    want = cumulative_field(
        fig.field_grids[-1].points.reshape(-1, 3),
        *plots.planar_arm_segments(*plots.planar_arm_state(1.0)),
    )
    np.testing.assert_allclose(fig.field_grids[-1].values.ravel(), want, rtol=1e-14)


def test_no_pyplot_and_backend_untouched(tmp_path):
    """plots.py draws on Agg directly: a user's backend stays, pyplot is never imported."""
    code = (
        "import matplotlib, sys; matplotlib.use('svg'); import dangerfield.plots as p; "
        "f = p.plot_point_field((1.0,), resolution=20); f.savefig(sys.argv[1]); "
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend(); "
        "assert 'matplotlib.pyplot' not in sys.modules"
    )
    out = tmp_path / "x.png"
    run = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert _png_size(out) == (1300, 380)


# ---------------------------------------------------------------- bad input


def _fails(capsys, argv, *needles):
    t0 = time.perf_counter()
    assert cli.main(argv) == 2
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, err
    return err, elapsed


@pytest.mark.parametrize("figure", ["point", "planar", "robot"])
def test_huge_grid_is_refused_before_allocating(capsys, tmp_path, figure):
    err, elapsed = _fails(
        capsys,
        ["plot", figure, "--resolution", "1000000", "--out", str(tmp_path / "x.png")],
        "resolution 1000000 is too large",
        "limit 2 GiB",
    )
    assert elapsed < 5.0
    assert not (tmp_path / "x.png").exists()


def test_huge_grid_python_api():
    with pytest.raises(ValueError, match="too large"):
        plots.point_field_grid(1.0, resolution=1_000_000)
    with pytest.raises(ValueError, match="too large"):
        plots.plot_planar_arm(resolution=20_000)  # 4 panels × 20000² points
    with pytest.raises(ValueError, match="too large"):
        plots.planar_arm_gif("never.gif", frames=1000, resolution=2000, progress=False)
    with pytest.raises(ValueError, match=">= 2"):
        plots.point_field_grid(1.0, resolution=1)
    with pytest.raises(ValueError, match="integer"):
        plots.point_field_grid(1.0, resolution=10.5)


def test_unknown_robot(capsys):
    _fails(capsys, ["plot", "robot", "--robot", "kuka"], "unknown robot 'kuka'", "puma560")


@pytest.mark.parametrize(
    "option, value, needles",
    [
        ("--q", "0,1,2", ["--q", "got 3 numbers", "expected 6 comma-separated numbers"]),
        ("--q", "0,1,x,0,0,0", ["--q", "'x' is not a number", "expected 6"]),
        ("--q", "", ["--q is empty", "expected 6"]),
        ("--dq", "1,2,3,4,5,6,7", ["--dq", "got 7 numbers", "expected 6"]),
        ("--dq", "nan,0,0,0,0,0", ["--dq", "not finite"]),
        ("--through", "1,2", ["--through", "expected 3"]),
    ],
)
def test_malformed_vectors(capsys, tmp_path, option, value, needles):
    _fails(
        capsys,
        [
            "plot",
            "robot",
            "--robot",
            "puma560",
            f"{option}={value}",
            "--resolution",
            "20",
            "--out",
            str(tmp_path / "x.png"),
        ],
        *needles,
    )
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["plot", "point", "--gamma", "0.5"], "gamma must be >= 1"),
        (["plot", "point", "--k1", "-1"], "k1 must be >= 0"),
        (["plot", "point", "--speeds", "1,fast"], "--speeds: 'fast' is not a number"),
        (["plot", "planar", "--alpha", "1"], "--alpha"),
        (["plot", "robot", "--planes", "xw"], "plane must be one of"),
        (
            ["plot", "point", "--out", "/nonexistent-dir/x.png", "--resolution", "10"],
            "No such file or directory",
        ),
    ],
)
def test_other_bad_input(capsys, argv, needle):
    _fails(capsys, argv, needle)


# --------------------------------------------------------------------------
# nothing is written before every option is checked (issue 16)


def test_planar_gif_options_are_checked_before_the_png_is_written(tmp_path, capsys):
    from dangerfield import cli

    png, gif = tmp_path / "arm.png", tmp_path / "arm.gif"
    for bad, match in (
        (["--fps", "0"], "fps must be > 0"),
        (["--frames", "0"], "frames must be an integer >= 1"),
        (["--t-max", "-1"], "t_max must be"),
    ):
        rc = cli.main(
            [
                "plot",
                "planar",
                "--out",
                str(png),
                "--gif",
                str(gif),
                "--resolution",
                "20",
                "--no-progress",
                *bad,
            ]
        )
        err = capsys.readouterr().err
        assert rc == 2 and match in err, err
        assert not png.exists() and not gif.exists()
    rc = cli.main(
        [
            "plot",
            "planar",
            "--out",
            str(png),
            "--gif",
            str(tmp_path / "no" / "a.gif"),
            "--resolution",
            "20",
            "--no-progress",
        ]
    )
    assert rc == 2 and not png.exists()
    assert "No such file or directory" in capsys.readouterr().err


def test_an_overflowing_point_field_is_refused_not_drawn(tmp_path, capsys):
    from dangerfield import cli

    out = tmp_path / "p.png"
    args = ["plot", "point", "--out", str(out), "--resolution", "20"]
    # k2 |v| = 1e608: the field overflows on the whole panel.
    rc = cli.main(args + ["--speeds", "1e308", "--k2", "1e300"])
    err = capsys.readouterr().err
    assert rc == 2 and "the field is not finite on" in err and "too large for a picture" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    # 1e308 m/s overflows only near and ahead of the point: drawn, with
    # ticks up to 1e308; and nothing is left beside the file.
    assert cli.main(args + ["--speeds", "1e308"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]
    assert cli.main(args + ["--speeds", "1"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]
