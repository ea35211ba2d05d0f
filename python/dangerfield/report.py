"""The report of a simulation: its files and figures.

:func:`write_outputs` writes, for a :class:`dangerfield.simulation.SimulationResult`:

``summary.json``
    :func:`dangerfield.simulation.summarize`. An infinite danger (an
    obstacle in contact with the robot) is a legitimate result, which JSON
    cannot hold as a number: it is written as the string ``"inf"``.
``timeseries.csv`` (the primary run) and ``timeseries_<run>.csv`` (the others)
    One row per sample, every number as ``repr`` (it round-trips exactly):
    ``t``, ``q1…qn``, ``dq1…dqn``, then per obstacle j the worst point
    ``r{j}_x, r{j}_y, r{j}_z``, the obstacle velocity subtracted
    ``v{j}_x, v{j}_y, v{j}_z``, ``static{j}``, ``kinetic{j}``, ``danger{j}``
    and ``distance{j}``, then ``m``, ``s`` (the speed scale), ``clock`` (the
    trajectory's τ), the tool point ``ee_x…`` and its target ``xd_x…``. The
    danger of obstacle j is the cumulative field of the robot's segments at
    (q, dq) with every link end velocity minus ``v{j}``, at ``r{j}``.
``obstacles.csv``
    ``t`` and per obstacle j its axis ends and their velocities and its radius
    (``a{j}_x…``, ``va{j}_x…``, ``b{j}_x…``, ``vb{j}_x…``, ``radius{j}``).
Figures (:data:`FIGURES`, drawn by :mod:`dangerfield.figures`)
    ``snapshots.png`` (postures and obstacles, Figs. 4 and 6), ``danger.png``
    (the danger of every run against Δ, split into its static and kinetic
    parts), ``switch.png`` (m and the speed scale s), ``distance.png`` (the
    distance between the obstacles and the robot's link capsules) and
    ``tool_point.png`` (Fig. 7); with ``gif=True`` also ``animation.gif``.

Writing is atomic as a set: everything goes into a fresh directory next to
the target, which then takes the target's place (a target that already holds
files gets the new ones moved in and the previous set's leftovers removed,
with Ctrl-C held off meanwhile). An interrupted or failed write leaves the
previous outputs or a complete new set, never a mix or a half-written file.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path
from typing import Callable, Dict, List, Union

import numpy as np

from . import robots as _robots

__all__ = ["FIGURES", "check_output_dir", "write_outputs", "write_set"]

#: The figures :func:`write_outputs` writes.
FIGURES = ("snapshots.png", "danger.png", "switch.png", "distance.png", "tool_point.png")
#: The file naming a set's files, so that a new set can replace an old one.
MANIFEST = ".dangerfield-outputs"


# ----------------------------------------------------------------------------
# files


def check_output_dir(out_dir: Union[str, "os.PathLike[str]"]) -> Path:
    """The output directory, checked before anything is computed.

    Raises ``NotADirectoryError`` / ``PermissionError`` (OSErrors) with a
    message naming the path when it exists as a file, lies under a file, or
    cannot be created.
    """
    out = Path(out_dir).expanduser()
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"the output path {out} exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise NotADirectoryError(f"the output path {out} lies under {parent}, which is a file")
    try:  # can a directory be made there? (os.access says yes to root on read-only mounts)
        os.rmdir(tempfile.mkdtemp(prefix=".dangerfield-probe-", dir=parent))
    except OSError as exc:
        raise PermissionError(
            f"the output path {out} cannot be created: {parent} is not writable ({exc.strerror})"
        ) from None
    return out


def _json_value(value):
    if isinstance(value, dict):
        return {k: _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, (np.generic,)):
        value = value.item()
    if isinstance(value, np.ndarray):
        return _json_value(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        if math.isnan(value):
            raise ValueError("the summary holds NaN; nothing written")
        return "inf" if value > 0 else "-inf"
    return value


def _write_csv(path: Path, header: List[str], table: np.ndarray) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in table.tolist():
            writer.writerow([repr(x) for x in row])


def timeseries_columns(nq: int, nv: int, n_obstacles: int) -> List[str]:
    """The header of a run's ``timeseries*.csv``."""
    cols = ["t"] + [f"q{i}" for i in range(1, nq + 1)] + [f"dq{i}" for i in range(1, nv + 1)]
    for j in range(n_obstacles):
        cols += [f"r{j}_{c}" for c in "xyz"] + [f"v{j}_{c}" for c in "xyz"]
        cols += [f"static{j}", f"kinetic{j}", f"danger{j}", f"distance{j}"]
    return cols + ["m", "s", "clock"] + [f"ee_{c}" for c in "xyz"] + [f"xd_{c}" for c in "xyz"]


def _timeseries(result, run) -> np.ndarray:
    parts = [result.t[:, None], run.q, run.dq]
    for j in range(run.danger.shape[1]):
        parts += [
            run.points[:, j],
            run.velocity[:, j],
            run.static[:, j : j + 1],
            run.kinetic[:, j : j + 1],
            run.danger[:, j : j + 1],
            run.distance[:, j : j + 1],
        ]
    parts += [run.m[:, None], run.s[:, None], run.clock[:, None], run.ee, run.x_desired]
    return np.column_stack(parts)


def obstacle_columns(n_obstacles: int) -> List[str]:
    cols = ["t"]
    for j in range(n_obstacles):
        for name in ("a", "va", "b", "vb"):
            cols += [f"{name}{j}_{c}" for c in "xyz"]
        cols.append(f"radius{j}")
    return cols


@contextlib.contextmanager
def _sigint_held():
    """Ctrl-C is held off (and raised afterwards) while the set is swapped in."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            raise KeyboardInterrupt


def _swap_in(tmp: Path, out: Path) -> None:
    names = sorted(p.name for p in tmp.iterdir())
    (tmp / MANIFEST).write_text("\n".join(names) + "\n")
    with _sigint_held():
        if not out.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
            os.rename(tmp, out)
            return
        old = out / MANIFEST
        stale = set(old.read_text().split()) if old.is_file() else set()
        for name in names + [MANIFEST]:
            os.replace(tmp / name, out / name)
        for name in stale - set(names):
            with contextlib.suppress(FileNotFoundError):
                (out / name).unlink()
        tmp.rmdir()


def write_outputs(
    result, out_dir: Union[str, "os.PathLike[str]"], *, gif: bool = False
) -> Dict[str, Path]:
    """Write the summary, the time series and the figures into ``out_dir``.

    See the module docstring. Returns the written paths by name (``"summary"``,
    ``"timeseries"``, ``"timeseries_<run>"``, ``"obstacles"``, each of
    :data:`FIGURES` without its suffix, and ``"animation"``).

    Raises
    ------
    ValueError
        The result holds a non-finite state or a NaN (nothing is written).
    OSError
        The directory cannot be written (nothing is left half-written).
    """
    out = check_output_dir(out_dir)
    for run in result.runs.values():
        if not (np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.ee))):
            raise ValueError(f"run {run.name!r} holds non-finite states; nothing written")
    summary = _json_value(result.summary)
    robot = result.robot_model if result.robot_model is not None else _robots.load(result.robot)

    def fill(tmp: Path) -> Dict[str, str]:
        names = {"summary": "summary.json"}
        with open(tmp / "summary.json", "w") as fh:
            json.dump(summary, fh, indent=2, allow_nan=False)
            fh.write("\n")
        for name, run in result.runs.items():
            key = "timeseries" if name == result.primary else f"timeseries_{name}"
            names[key] = f"{key}.csv"
            header = timeseries_columns(run.q.shape[1], run.dq.shape[1], run.danger.shape[1])
            _write_csv(tmp / names[key], header, _timeseries(result, run))
        names["obstacles"] = "obstacles.csv"
        K, N = result.obstacles.shape[:2]
        _write_csv(
            tmp / "obstacles.csv",
            obstacle_columns(N),
            np.column_stack([result.t[:, None], result.obstacles.reshape(K, N * 13)]),
        )
        from . import figures

        for fname in FIGURES:
            fig = getattr(figures, fname[:-4])(result, robot)
            fig.savefig(tmp / fname, dpi=fig.dpi)
            names[fname[:-4]] = fname
        if gif:
            names["animation"] = "animation.gif"
            figures.animation(result, robot, tmp / "animation.gif")
        return names

    return write_set(out, fill)


def write_set(
    out_dir: Union[str, "os.PathLike[str]"], fill: Callable[[Path], Dict[str, str]]
) -> Dict[str, Path]:
    """Write a set of files into ``out_dir`` atomically, as :func:`write_outputs` does.

    ``fill(tmp)`` writes the files into the fresh directory ``tmp`` and
    returns their names by key; the set then takes the place of the previous
    one (see the module docstring). Returns the written paths by key.
    """
    out = check_output_dir(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        names = fill(tmp)
        _swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {key: out / fname for key, fname in names.items()}
