"""The simulations (Section VI and the crossing scenario) and their outputs.

The acceptance tests run every scenario for the Puma 560 and the Panda (each
with all its runs) and check what the figures show: no chatter, the danger
kept below Δ, the tool point returning, and for ``crossing`` the issue's
numbers (baseline above Δ, speed scaling within 1.05 Δ, no contact, the stroke
finished within 1 mm of where an undisturbed run ends).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dangerfield as df
from dangerfield import cli, report, robots, scenarios
from dangerfield.simulation import SimulationDivergedError, simulate

ROBOTS = ("puma560", "panda")
RUN_KEYS = {
    "max_danger",
    "max_static",
    "max_kinetic",
    "kinetic_share_at_peak",
    "kinetic_share_max",
    "max_ee_error",
    "final_ee_error",
    "m_transitions",
    "suspended_fraction",
    "min_m",
    "min_s",
    "max_torque_step",
    "min_distance",
    "task_delay",
}
SUMMARY_KEYS = RUN_KEYS | {
    "scenario",
    "robot",
    "primary",
    "threshold",
    "k1",
    "k2",
    "gamma",
    "k_F",
    "max_danger_baseline",
    "duration",
    "dt",
    "runs",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs():
    """Every (robot, scenario), run once."""
    return {(r, s): simulate(s, r) for r in ROBOTS for s in scenarios.SCENARIOS}


# --------------------------------------------------------------------------
# acceptance


@pytest.mark.parametrize("robot", ROBOTS)
def test_line_scenario_figs_4_5(runs, robot):
    res = runs[(robot, "line")]
    s = res.summary
    run, base = res.run, res.baseline
    assert s["threshold"] == 20.0
    assert s["max_danger"] < s["threshold"]  # the danger stays below Δ ...
    assert s["min_m"] > 0.5 and s["m_transitions"] == 0  # ... the task never stops
    assert s["max_ee_error"] < 5e-3  # the tool point holds (< 5 mm throughout)
    assert s["max_danger"] <= 0.8 * s["max_danger_baseline"]  # ≥ 20 % below the baseline
    # The danger is eased by null-space motion: the posture changes while the tool point holds.
    assert np.abs(run.q[-1] - run.q[0]).max() > 0.1
    # The obstacle does approach: the baseline danger grows over the run.
    assert base.danger[-1, 0] > base.danger[0, 0]
    # The sphere moves, and its motion is in the field (relative motion).
    v = res.obstacles[:, 0, 3:6]
    assert np.all(np.linalg.norm(v, axis=1) > 0.05)
    assert np.array_equal(run.velocity[:, 0], v)
    assert np.all(base.kinetic[:, 0] != 0.0)
    # The worst point lies on the sphere.
    radius = res.parameters["obstacle"]["radius"]
    centres = res.obstacles[:, 0, 0:3]
    assert np.allclose(np.linalg.norm(run.points[:, 0] - centres, axis=1), radius, rtol=1e-12)


@pytest.mark.parametrize("robot", ROBOTS)
def test_circle_scenario_figs_6_7(runs, robot):
    res = runs[(robot, "circle")]
    s = res.summary
    delta = s["threshold"]
    run = res.run
    assert run.max_danger.max() > 0.9 * delta  # the danger reaches the ramp ...
    assert s["min_m"] < 0.5 and s["suspended_fraction"] > 0.05  # ... the task is suspended ...
    assert s["max_ee_error"] >= 5e-3  # ... and the tool point leaves its target (≥ 5 mm),
    assert s["final_ee_error"] < 1e-3  # to return once the danger has dropped (< 1 mm).
    assert s["max_danger"] <= delta  # the danger stays at most Δ ...
    assert s["m_transitions"] <= 4  # ... without chatter (m crosses 0.5 at most 4 times)
    # Held still, the robot would be hit: the sphere reaches its link capsules.
    assert s["runs"]["baseline"]["min_distance"] <= 0.0
    assert s["max_danger_baseline"] == math.inf
    assert s["min_distance"] > 0.0  # the controlled robot is not
    # The task resumes: m = 1 over the last second.
    assert np.all(run.m[res.t > res.t[-1] - 1.0] == 1.0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_crossing_scenario(runs, robot):
    res = runs[(robot, "crossing")]
    s = res.summary
    delta = s["threshold"]
    r = s["runs"]
    assert set(r) == {"baseline", "paper", "speed_scaling"}
    # Without danger control the danger exceeds Δ, and its kinetic part is a
    # good part of it: at least 30 % at the peak.
    assert r["baseline"]["max_danger"] > delta
    assert r["baseline"]["kinetic_share_at_peak"] >= 0.3
    # With speed scaling the peak stays within 1.05 Δ.
    assert r["speed_scaling"]["max_danger"] <= 1.05 * delta
    for name in ("paper", "speed_scaling"):
        run = r[name]
        assert run["m_transitions"] <= 4, name
        assert run["min_distance"] > 0.0, name  # the human and the robot never touch
        # After the arm withdraws the stroke resumes and ends where an undisturbed
        # run ends (the trajectory's end, held at rest), within 1 mm.
        assert run["final_offset"] < 1e-3, name
        assert 0.0 <= run["task_delay"] < 4.0, name
    assert r["baseline"]["min_distance"] > 0.0
    # Speed scaling slows the stroke (s < 1) and finishes it later.
    assert r["speed_scaling"]["min_s"] < 0.7
    assert r["speed_scaling"]["task_delay"] > 0.0
    # The stroke: 0.4 m, peak tool speed ≥ 0.5 m/s.
    base = res.baseline
    speed = np.linalg.norm(np.diff(base.x_desired, axis=0), axis=1) / np.diff(res.t)
    assert speed.max() >= 0.5
    assert np.ptp(base.x_desired, axis=0).max() == pytest.approx(0.4, rel=1e-6)
    # The arm reaches in, stays and withdraws within the run.
    hand = res.obstacles[:, 2, 6:9]
    gap = np.linalg.norm(hand - base.x_desired[0], axis=1)
    assert gap[0] > gap.min() + 0.2 and gap[-1] > gap.min() + 0.2


def test_crossing_undisturbed_run_ends_where_the_trajectory_does():
    """The reference of ``final_offset``: without the person, the same controller's
    tool point ends at the trajectory's end."""
    robot = robots.load("panda")
    p = scenarios.parameters(robot, "crossing")
    far = np.asarray(p["obstacle"]["out"]) + [10.0, 0.0, 0.0]
    res = simulate(
        "crossing",
        robot,
        params={"obstacle": {"in": far.tolist(), "out": far.tolist()}},
        runs=("speed_scaling",),
    )
    assert res.run.summary["final_offset"] < 1e-4
    assert res.run.summary["task_delay"] == pytest.approx(0.0, abs=2e-3)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_runs_stay_within_joint_limits(runs, robot, scenario):
    res = runs[(robot, scenario)]
    model = robots.load(robot).model
    for run in res.runs.values():
        assert np.all(run.q >= model.lowerPositionLimit)
        assert np.all(run.q <= model.upperPositionLimit)
        assert np.all(np.isfinite(run.tau))


@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_reported_dangers_recompute_from_q_dq_and_the_columns(runs, scenario):
    """Every reported danger is the field of the robot's segments at (q, dq), with
    the obstacle velocity subtracted, at the worst point."""
    res = runs[("panda", scenario)]
    robot = robots.load("panda")
    p = res.parameters["controller"]
    kw = dict(k1=p["k1"], k2=p["k2"], gamma=p["gamma"])
    for run in res.runs.values():
        for k in np.linspace(0, len(res.t) - 1, 7).astype(int):
            r_a, v_a, r_b, v_b = robot.segments(run.q[k], run.dq[k])
            for j in range(run.danger.shape[1]):
                if not math.isfinite(run.danger[k, j]):
                    continue
                v_o = run.velocity[k, j]
                S, K = df.field_parts(run.points[k, j], r_a, v_a - v_o, r_b, v_b - v_o, **kw)
                assert S == pytest.approx(run.static[k, j], rel=1e-12)
                assert K == pytest.approx(run.kinetic[k, j], rel=1e-10, abs=1e-12 * S)
                assert run.danger[k, j] == pytest.approx(S + K, rel=1e-12)


def test_results_are_consistent(runs):
    res = runs[("puma560", "circle")]
    K = len(res.t) - 1
    assert K == 5000 and res.t[-1] == pytest.approx(5.0)
    robot = robots.load("puma560")
    run = res.run
    for k in (0, 1234, K):
        assert np.allclose(run.ee[k], robot.tool_point(run.q[k]), atol=1e-14)
    assert np.allclose(run.ee[0], run.x_desired[0])
    rows = scenarios.obstacle_rows(res.parameters["obstacle"], res.t)
    assert np.array_equal(res.obstacles, rows)
    s = res.summary
    assert SUMMARY_KEYS <= set(s)
    assert s["max_ee_error"] == pytest.approx(np.max(run.ee_error))
    assert s["suspended_fraction"] == pytest.approx(np.mean(run.m < 0.5))
    crossings = np.count_nonzero(np.diff(np.sign(run.m - 0.5)[run.m != 0.5]))
    assert s["m_transitions"] == crossings
    assert s["max_torque_step"] == pytest.approx(np.abs(np.diff(run.tau, axis=0)).max())
    for name, r in s["runs"].items():
        assert RUN_KEYS <= set(r), name


def test_unknown_robots_get_a_default_geometry():
    robot = robots.load("ur5")
    assert "ur5" not in scenarios.PARAMETERS
    for scenario in ("line", "circle"):
        p = scenarios.parameters(robot, scenario)
        assert p["obstacle"]["kind"] == scenario
        res = simulate(scenario, robot, duration=0.3)
        for run in res.runs.values():
            assert np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.danger))
        assert res.summary["robot"] == "ur5"
    with pytest.raises(ValueError, match="no 'crossing' scenario for robot 'ur5'"):
        simulate("crossing", robot)
    # The circle passes close to the home tool point.
    p = scenarios.default_parameters(robot, "circle")
    t = np.linspace(0.0, 5.0, 501)
    path = scenarios.obstacle_rows(p["obstacle"], t)[:, 0, 0:3]
    x0 = robot.tool_point(robot.q_home)
    gap = np.linalg.norm(path - x0, axis=1).min() - p["obstacle"]["radius"]
    assert 0.0 < gap < 0.05


def test_urdf_path_runs():
    urdf = robots._example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    res = simulate("line", str(urdf), duration=0.2)
    assert np.all(np.isfinite(res.run.q))


# --------------------------------------------------------------------------
# outputs


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def _check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    import matplotlib.image

    img = matplotlib.image.imread(str(path))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert float(np.std(img[..., :3])) > 0.05  # not a blank page


def test_write_outputs_round_trip(runs, tmp_path):
    res = runs[("panda", "crossing")]
    paths = report.write_outputs(res, tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary == json.loads(json.dumps(res.summary))
    n, N = 7, 3
    for name, run in res.runs.items():
        key = "timeseries" if name == res.primary else f"timeseries_{name}"
        header, table = _read_csv(paths[key])
        assert header == report.timeseries_columns(n, n, N)
        assert header[1 + 2 * n : 1 + 2 * n + 10] == [
            "r0_x",
            "r0_y",
            "r0_z",
            "v0_x",
            "v0_y",
            "v0_z",
            "static0",
            "kinetic0",
            "danger0",
            "distance0",
        ]
        assert table.shape == (len(res.t), len(header))
        col = {h: i for i, h in enumerate(header)}
        # Full precision: the numbers read back are the very floats of the result.
        assert np.array_equal(table[:, 0], res.t)
        assert np.array_equal(table[:, 1 : 1 + n], run.q)
        assert np.array_equal(table[:, 1 + n : 1 + 2 * n], run.dq)
        for j in range(N):
            assert np.array_equal(table[:, col[f"danger{j}"]], run.danger[:, j])
            assert np.array_equal(table[:, col[f"static{j}"]], run.static[:, j])
            assert np.array_equal(table[:, col[f"kinetic{j}"]], run.kinetic[:, j])
            assert np.array_equal(table[:, [col[f"r{j}_{c}"] for c in "xyz"]], run.points[:, j])
            assert np.array_equal(table[:, [col[f"v{j}_{c}"] for c in "xyz"]], run.velocity[:, j])
        assert np.array_equal(table[:, col["s"]], run.s)
        assert np.array_equal(table[:, col["m"]], run.m)
    header, table = _read_csv(paths["obstacles"])
    assert header == report.obstacle_columns(N)
    assert np.array_equal(table[:, 1:].reshape(res.obstacles.shape), res.obstacles)
    for name in report.FIGURES:
        _check_png(paths[name[:-4]])
    assert (tmp_path / "out" / report.MANIFEST).is_file()
    # Nothing else is left beside the target.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_outputs_replace_a_previous_set_whole(runs, tmp_path):
    out = tmp_path / "out"
    report.write_outputs(runs[("panda", "crossing")], out)
    assert (out / "timeseries_paper.csv").exists()
    (out / "notes.txt").write_text("mine")  # a user's file is left alone
    report.write_outputs(runs[("panda", "line")], out)
    assert not (out / "timeseries_paper.csv").exists()  # the old set's leftovers go
    assert (out / "timeseries_baseline.csv").exists()
    assert json.loads((out / "summary.json").read_text())["scenario"] == "line"
    assert (out / "notes.txt").read_text() == "mine"


def test_a_failed_write_leaves_the_previous_set(runs, tmp_path, monkeypatch):
    out = tmp_path / "out"
    report.write_outputs(runs[("panda", "line")], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    from dangerfield import figures

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(figures, "distance", broken)
    with pytest.raises(OSError, match="disk full"):
        report.write_outputs(runs[("puma560", "circle")], out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left


def test_an_infinite_danger_is_written_as_json_can_hold_it(runs, tmp_path):
    res = runs[("puma560", "circle")]
    assert res.summary["max_danger_baseline"] == math.inf
    paths = report.write_outputs(res, tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())
    assert summary["max_danger_baseline"] == "inf"
    assert summary["runs"]["baseline"]["max_danger"] == "inf"


def test_cli_simulate(tmp_path, capsys):
    out = tmp_path / "sim"
    rc = cli.main(
        ["simulate", "circle", "--robot", "puma560", "--out", str(out), "--duration", "0.3"]
    )
    assert rc == 0
    captured = capsys.readouterr()
    assert str(out.resolve()) in captured.out and "max_danger" in captured.out
    assert "puma560 circle" in captured.err  # the tqdm progress bar
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "circle" and summary["robot"] == "puma560"
    header, table = _read_csv(out / "timeseries.csv")
    assert header[:2] == ["t", "q1"] and header[-6:] == [
        "ee_x",
        "ee_y",
        "ee_z",
        "xd_x",
        "xd_y",
        "xd_z",
    ]
    assert len(table) == 301
    # Deterministic: the CSV holds exactly the floats a direct simulate() gives.
    res = simulate("circle", "puma560", duration=0.3)
    assert np.array_equal(table[:, header.index("danger0")], res.run.danger[:, 0])
    for name in report.FIGURES:
        _check_png(out / name)


def test_cli_simulate_gif(tmp_path):
    out = tmp_path / "g"
    assert (
        cli.main(
            ["simulate", "line", "--out", str(out), "--duration", "0.2", "--gif", "--no-progress"]
        )
        == 0
    )
    assert (out / "animation.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_run_demo(runs, tmp_path, monkeypatch, capsys):
    from dangerfield import simulation

    calls = []

    def fake_simulate(scenario, robot, **kwargs):
        calls.append((scenario, robot))
        return runs[(robot, scenario)]

    monkeypatch.setattr(simulation, "simulate", fake_simulate)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["demo"]) == 0
    assert calls == [("line", "puma560")]
    out = capsys.readouterr().out
    assert "dangerfield-demo" in out and "max_danger_baseline" in out
    summary = json.loads((tmp_path / "dangerfield-demo" / "summary.json").read_text())
    assert summary["robot"] == "puma560"
    for name in report.FIGURES:
        _check_png(tmp_path / "dangerfield-demo" / name)


# --------------------------------------------------------------------------
# errors


# A stiff gain without damping diverges under the 1 ms semi-implicit Euler step
# once the arm moves: "crossing" drives it along its stroke from the start. (An
# arm holding its posture in "line" starts at an exact equilibrium, T = b + g,
# where q̈ is exactly zero and a stiff gain has nothing to amplify.)


def test_diverging_simulation_names_the_step():
    with pytest.raises(SimulationDivergedError, match=r"at step \d+ \(t = \d\.\d{3} s\)") as info:
        simulate("crossing", "puma560", duration=1.0, params={"kp": 1e9, "kd": 0.0})
    err = info.value
    assert isinstance(err, ValueError)
    assert 0 < err.step <= 1000 and err.time == pytest.approx(err.step * 1e-3)


def test_cli_reports_divergence_and_writes_nothing(tmp_path, monkeypatch, capsys):
    bad = scenarios.parameters(robots.load("puma560"), "crossing")
    bad["controller"].update(kp=1e9, kd=0.0)
    monkeypatch.setitem(scenarios.PARAMETERS["puma560"], "crossing", bad)
    out = tmp_path / "never"
    rc = cli.main(["simulate", "crossing", "--out", str(out), "--duration", "1", "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("dangerfield simulate: error:") and "step" in err
    assert err.count("\n") == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", ("file", "under_file", "unwritable"))
def test_cli_bad_output_paths_are_one_line_errors(tmp_path, capsys, where):
    f = tmp_path / "a_file"
    f.write_text("x")
    # (/proc takes no new directories, whoever asks: root too)
    out = {"file": f, "under_file": f / "sub" / "dir", "unwritable": "/proc/dangerfield/out"}[where]
    rc = cli.main(["simulate", "line", "--out", str(out), "--duration", "0.01", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("dangerfield simulate: error: the output path") and err.count("\n") == 1
    assert f.read_text() == "x"


def test_ctrl_c_during_simulate_leaves_nothing_and_exits_130(tmp_path):
    """SIGINT while the simulation runs: no partial set, exit 130, one line."""
    out = tmp_path / "out"
    script = textwrap.dedent(
        f"""
        import os, signal, threading, sys
        # As in a terminal: a job started in the background by a
        # non-interactive shell inherits SIGINT ignored.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from dangerfield import cli, simulation
        real = simulation._run
        once = threading.Lock()
        def run(*a, **k):
            # One Ctrl-C, 0.3 s after the first of the runs (which run side by
            # side) starts: a timer per run sent a second one, at times after
            # the first had ended the program, into the interpreter's shutdown.
            if once.acquire(blocking=False):
                threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
            return real(*a, **k)
        simulation._run = run
        sys.exit(cli.main(["simulate", "crossing", "--robot", "panda", "--out", {str(out)!r},
                           "--no-progress"]))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "dangerfield simulate: interrupted; previous outputs, if any, are unchanged"
    ]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_unknown_robot_and_scenario(capsys):
    with pytest.raises(ValueError, match="unknown robot 'r2d2'"):
        simulate("line", "r2d2")
    with pytest.raises(ValueError, match="unknown scenario 'square'"):
        simulate("square", "puma560")
    with pytest.raises(FileNotFoundError):
        simulate("line", "/no/such/robot.urdf")
    assert cli.main(["simulate", "line", "--robot", "r2d2", "--no-progress"]) == 2
    assert "unknown robot 'r2d2'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["simulate", "square"])
    with pytest.raises(ValueError, match=r"unknown run\(s\) \['fast'\]"):
        simulate("line", "puma560", runs=("fast",))


def test_bad_simulation_arguments():
    with pytest.raises(ValueError, match="dt must be"):
        simulate("line", "puma560", dt=0.0)
    with pytest.raises(ValueError, match="duration must be"):
        simulate("line", "puma560", duration=-1.0)
    with pytest.raises(ValueError, match="unknown simulation parameter 'kq'"):
        simulate("line", "puma560", duration=0.01, params={"kq": 1.0})
    with pytest.raises(ValueError, match="k_F must be"):
        simulate("line", "puma560", duration=0.01, params={"k_F": -1.0})
    # An overflowing parameter set is an error up front, not a NaN run.
    with pytest.raises(ValueError, match=r"k2 \* gamma must be finite"):
        simulate("line", "puma560", duration=0.01, params={"k2": 1e300, "gamma": 1e300})
    with pytest.raises(ValueError, match="thresholds must be > 0"):
        simulate("line", "puma560", duration=0.01, params={"thresholds": 0.0})
    assert math.isfinite(simulate("line", "puma560", duration=0.01).summary["max_danger"])


def test_a_sphere_reaching_the_robot_is_a_legitimate_infinite_danger(tmp_path):
    res = simulate("line", "puma560", duration=0.05, params={"obstacle": {"radius": 10.0}})
    assert res.run.danger[0, 0] == math.inf and res.run.m[0] == 0.0
    assert np.all(np.isfinite(res.run.tau))
    paths = report.write_outputs(res, tmp_path / "out")
    assert json.loads(paths["summary"].read_text())["max_danger"] == "inf"


def test_sigint_is_held_while_a_set_is_swapped_in(runs, tmp_path, monkeypatch):
    """A Ctrl-C during the swap is raised after it: the new set is whole."""
    out = tmp_path / "out"
    real = report.os.replace
    sent = []

    def replace(a, b):
        if not sent:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)
        return real(a, b)

    report.write_outputs(runs[("panda", "line")], out)
    monkeypatch.setattr(report.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        report.write_outputs(runs[("panda", "crossing")], out)
    assert sent
    assert json.loads((out / "summary.json").read_text())["scenario"] == "crossing"
    assert (out / "timeseries_paper.csv").exists()


@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_every_step_follows_abas_forward_dynamics(runs, scenario):
    """The loop's q̈ (the controller's, from its own factor of M) is what
    Pinocchio's ABA gives at each recorded (q, q̇, T): q̇ₖ₊₁ = q̇ₖ + dt q̈ₖ to
    rounding, in every run (measured: at most 1.5e-16 relative)."""
    import pinocchio as pin

    res = runs[("panda", scenario)]
    model = robots.load("panda").model
    data = model.createData()
    dt = res.t[1] - res.t[0]
    for run in res.runs.values():
        for k in np.linspace(0, len(res.t) - 2, 40).astype(int):
            ddq = pin.aba(model, data, run.q[k], run.dq[k], run.tau[k])
            got = run.dq[k + 1]
            want = run.dq[k] + dt * ddq
            assert np.abs(got - want).max() <= 1e-13 * (1.0 + np.abs(want).max())
            assert np.array_equal(run.q[k + 1], run.q[k] + dt * run.dq[k + 1])


def test_the_integrator_adds_exactly_where_pinocchio_does():
    """The loop's q ⊕ v: a plain sum for nq = nv (every joint type with a
    vector-space configuration), bit for bit Pinocchio's integrate; the
    Lie-group step for the others (here a spherical joint's quaternion)."""
    import pinocchio as pin

    from dangerfield.simulation import _integrator

    rng = np.random.default_rng(5)
    vector_space = pin.Model()
    parent = 0
    for i, j in enumerate(
        [
            pin.JointModelRX(),
            pin.JointModelPY(),
            pin.JointModelSphericalZYX(),
            pin.JointModelUniversal(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
            pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
            pin.JointModelTranslation(),
        ]
    ):
        parent = vector_space.addJoint(parent, j, pin.SE3.Random(), f"j{i}")
    models = [robots.load(n).model for n in ("puma560", "panda", "ur5")] + [vector_space]
    for model in models:
        assert model.nq == model.nv
        step = _integrator(model)
        for _ in range(20):
            q = rng.normal(size=model.nq) * 3
            v = rng.normal(size=model.nv) * 1e-3
            np.testing.assert_array_equal(step(q, v), pin.integrate(model, q, v))
    curved = pin.Model()
    curved.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    q, v = pin.neutral(curved), np.array([0.3, -0.2, 0.1])
    np.testing.assert_array_equal(_integrator(curved)(q, v), pin.integrate(curved, q, v))
    assert np.linalg.norm(_integrator(curved)(q, v)) == pytest.approx(1.0)
