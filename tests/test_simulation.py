"""The simulations of Section VI (Figs. 4–7) and their outputs.

The acceptance test runs both scenarios for the Puma 560 and the Panda (each
with its baseline) and checks what the paper's figures show.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from dangerfield import cli, robots, simulation
from dangerfield.simulation import SimulationDivergedError, simulate, write_outputs

SUMMARY_KEYS = {
    "scenario",
    "robot",
    "threshold",
    "k1",
    "k2",
    "gamma",
    "k_F",
    "max_danger",
    "max_danger_baseline",
    "max_ee_error",
    "final_ee_error",
    "suspended_fraction",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs():
    """Every (robot, scenario) of the acceptance test, run once (≈ 1–2 s each)."""
    return {(r, s): simulate(s, r) for r in ("puma560", "panda") for s in simulation.SCENARIOS}


# --------------------------------------------------------------------------
# acceptance: the numbers the paper's figures show


@pytest.mark.parametrize("robot", ("puma560", "panda"))
def test_line_scenario_figs_4_5(runs, robot):
    res = runs[(robot, "line")]
    s = res.summary
    delta = s["threshold"]
    assert delta == 20.0
    assert s["max_danger"] < delta  # the danger stays below Δ ...
    assert s["suspended_fraction"] == 0.0 and np.all(res.m == 1.0)  # ... so the task never stops
    assert s["max_ee_error"] < 1e-3  # the tool point holds (< 1 mm throughout)
    assert s["max_danger"] <= 0.9 * s["max_danger_baseline"]  # at least 10 % below the baseline
    # The danger is eased by null-space motion: the posture changes while the tool point holds.
    assert np.abs(res.q[-1] - res.q[0]).max() > 0.1
    # The obstacle does approach: the baseline danger grows over the run.
    assert res.danger_baseline[-1] > res.danger_baseline[0]
    # The danger is taken at the sphere's point nearest the robot.
    radius = res.parameters["obstacle"]["radius"]
    assert np.allclose(np.linalg.norm(res.obstacle_point - res.obstacle, axis=1), radius)


@pytest.mark.parametrize("robot", ("puma560", "panda"))
def test_circle_scenario_figs_6_7(runs, robot):
    res = runs[(robot, "circle")]
    s = res.summary
    delta = s["threshold"]
    assert np.any(res.danger > delta)  # the danger exceeds Δ ...
    assert np.any(res.m == 0.0)  # ... the task is suspended ...
    assert s["max_ee_error"] >= 5e-3  # ... and the tool point leaves its target (≥ 5 mm),
    assert s["final_ee_error"] < 1e-3  # to return once the danger has dropped (< 1 mm).
    assert s["max_danger"] < 1.15 * delta  # the danger stays near Δ while suspended ...
    assert s["max_danger_baseline"] > 1.4 * delta  # ... far below the uncontrolled peak
    suspended = res.m < 0.5
    assert np.all(res.danger[suspended] > 0.9 * delta)
    assert 0.0 < s["suspended_fraction"] < 0.5
    # The task resumes: m = 1 over the last second.
    assert np.all(res.m[res.t > res.t[-1] - 1.0] == 1.0)


@pytest.mark.parametrize("robot", ("puma560", "panda"))
@pytest.mark.parametrize("scenario", simulation.SCENARIOS)
def test_runs_stay_within_joint_limits(runs, robot, scenario):
    res = runs[(robot, scenario)]
    model = robots.load(robot).model
    assert np.all(res.q >= model.lowerPositionLimit) and np.all(res.q <= model.upperPositionLimit)
    assert np.all(np.isfinite(res.tau))


def test_results_are_consistent(runs):
    res = runs[("puma560", "circle")]
    K = len(res.t) - 1
    assert K == 5000 and res.t[-1] == pytest.approx(5.0)
    robot = robots.load("puma560")
    for k in (0, 1234, K):
        assert np.allclose(res.ee[k], robot.tool_point(res.q[k]), atol=1e-14)
    assert np.allclose(res.ee[0], res.x_desired)
    assert np.allclose(res.obstacle, simulation.obstacle_path(res.parameters["obstacle"], res.t))
    s = res.summary
    assert s["max_ee_error"] == pytest.approx(np.max(res.ee_error))
    assert s["suspended_fraction"] == pytest.approx(np.mean(res.m < 0.5))
    for key in SUMMARY_KEYS:
        assert key in s


def test_unknown_robots_get_a_default_geometry():
    robot = robots.load("ur5")
    assert "ur5" not in simulation.PARAMETERS
    for scenario in simulation.SCENARIOS:
        p = simulation.parameters(robot, scenario)
        assert p["obstacle"]["kind"] == scenario
        res = simulate(scenario, robot, duration=0.3)
        assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.danger))
        assert res.summary["robot"] == "ur5"
    # The circle passes close to the home tool point; the line approaches the arm.
    p = simulation.default_parameters(robot, "circle")
    t = np.linspace(0.0, 5.0, 501)
    path = simulation.obstacle_path(p["obstacle"], t)
    x0 = robot.tool_point(robot.q_home)
    gap = np.linalg.norm(path - x0, axis=1).min() - p["obstacle"]["radius"]
    assert 0.0 < gap < 0.05


def test_urdf_path_runs(tmp_path):
    urdf = robots._example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    res = simulate("line", str(urdf), duration=0.2)
    assert np.all(np.isfinite(res.q))


# --------------------------------------------------------------------------
# outputs


def test_write_outputs_round_trip(runs, tmp_path):
    res = runs[("panda", "line")]
    paths = write_outputs(res, tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary == json.loads(json.dumps(res.summary))
    with open(paths["timeseries"], newline="") as fh:
        rows = list(csv.reader(fh))
    n = 7
    header = rows[0]
    assert header == (
        ["t"]
        + [f"q{i}" for i in range(1, n + 1)]
        + [f"dq{i}" for i in range(1, n + 1)]
        + ["obs_x", "obs_y", "obs_z", "danger", "m", "ee_x", "ee_y", "ee_z"]
    )
    table = np.array([[float(x) for x in row] for row in rows[1:]])
    assert table.shape == (len(res.t), len(header))
    # Full precision: the numbers read back are the very floats of the result.
    assert np.array_equal(table[:, 0], res.t)
    assert np.array_equal(table[:, 1 : 1 + n], res.q)
    assert np.array_equal(table[:, 1 + n : 1 + 2 * n], res.dq)
    assert np.array_equal(table[:, 1 + 2 * n : 4 + 2 * n], res.obstacle)
    assert np.array_equal(table[:, 4 + 2 * n], res.danger)
    assert np.array_equal(table[:, 5 + 2 * n], res.m)
    assert np.array_equal(table[:, 6 + 2 * n :], res.ee)
    for name in ("snapshots", "danger", "tool_point"):
        _check_png(paths[name])


def _check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    import matplotlib.image

    img = matplotlib.image.imread(str(path))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert float(np.std(img[..., :3])) > 0.05  # not a blank page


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
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "circle" and summary["robot"] == "puma560"
    with open(out / "timeseries.csv", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    assert header[:2] == ["t", "q1"] and header[-3:] == ["ee_x", "ee_y", "ee_z"]
    assert len(rows) == 301
    # Deterministic: the CSV holds exactly the floats a direct simulate() gives.
    res = simulate("circle", "puma560", duration=0.3)
    table = np.array([[float(x) for x in r] for r in rows])
    assert np.array_equal(table[:, header.index("danger")], res.danger)
    for name in simulation.FIGURES:
        _check_png(out / name)


def test_run_demo(runs, tmp_path, monkeypatch, capsys):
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
    for name in simulation.FIGURES:
        _check_png(tmp_path / "dangerfield-demo" / name)


# --------------------------------------------------------------------------
# errors


def test_diverging_simulation_names_the_step():
    with pytest.raises(SimulationDivergedError, match=r"at step \d+ \(t = \d\.\d{3} s\)") as info:
        simulate("line", "puma560", duration=1.0, params={"kp": 1e9, "kd": 0.0})
    err = info.value
    assert isinstance(err, ValueError)
    assert 0 < err.step <= 1000 and err.time == pytest.approx(err.step * 1e-3)


def test_cli_reports_divergence_and_writes_nothing(tmp_path, monkeypatch, capsys):
    bad = simulation.parameters(robots.load("puma560"), "line")
    bad["controller"].update(kp=1e9, kd=0.0)
    monkeypatch.setitem(simulation.PARAMETERS["puma560"], "line", bad)
    out = tmp_path / "never"
    rc = cli.main(["simulate", "line", "--out", str(out), "--duration", "1", "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("dangerfield simulate: error:") and "step" in err
    assert not out.exists()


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


def test_bad_simulation_arguments():
    with pytest.raises(ValueError, match="dt must be"):
        simulate("line", "puma560", dt=0.0)
    with pytest.raises(ValueError, match="duration must be"):
        simulate("line", "puma560", duration=-1.0)
    with pytest.raises(ValueError, match="unknown simulation parameter 'kq'"):
        simulate("line", "puma560", duration=0.01, params={"kq": 1.0})
    with pytest.raises(ValueError, match="k_F must be"):
        simulate("line", "puma560", duration=0.01, params={"k_F": -1.0})
    assert math.isfinite(simulate("line", "puma560", duration=0.01).summary["max_danger"])
