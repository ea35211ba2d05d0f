"""The installed package as a user meets it: its version, its command line, and
what `pip install .` says on a machine without Rust.

CI runs this suite against the installed wheel, from outside the source tree;
the tests that need the source tree (Cargo.toml, pyproject.toml) find it
beside this file and are skipped where it is absent.
"""

import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

import dangerfield

SOURCE = Path(__file__).resolve().parents[1]
needs_source = pytest.mark.skipif(
    not (SOURCE / "Cargo.toml").is_file() or not (SOURCE / "pyproject.toml").is_file(),
    reason="the source tree is not beside the tests",
)


def _run(*args, **kwargs):
    return subprocess.run(args, capture_output=True, text=True, timeout=600, **kwargs)


def test_version_is_the_installed_metadata():
    assert dangerfield.__version__ == importlib.metadata.version("dangerfield")
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", dangerfield.__version__)


@needs_source
def test_version_comes_from_cargo_toml():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    def read(name):
        return tomllib.loads((SOURCE / name).read_text(encoding="utf-8"))

    # One place: pyproject leaves the version to maturin, which takes Cargo.toml's.
    project = read("pyproject.toml")["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert dangerfield.__version__ == read("Cargo.toml")["package"]["version"]


def test_python_m_dangerfield_version():
    run = _run(sys.executable, "-m", "dangerfield", "--version")
    assert run.returncode == 0, run.stderr
    assert run.stdout == f"dangerfield {dangerfield.__version__}\n"


def test_console_script_version():
    script = shutil.which("dangerfield", path=sysconfig.get_path("scripts"))
    assert script is not None, f"no dangerfield script in {sysconfig.get_path('scripts')}"
    run = _run(script, "--version")
    assert run.returncode == 0, run.stderr
    assert run.stdout == f"dangerfield {dangerfield.__version__}\n"


def test_python_m_dangerfield_lists_the_commands():
    run = _run(sys.executable, "-m", "dangerfield", "--help")
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("usage: dangerfield ")
    for command in ("demo", "simulate", "plot", "--version"):
        assert command in run.stdout
    # Without a command: argparse's usage error, exit status 2, no traceback.
    run = _run(sys.executable, "-m", "dangerfield")
    assert run.returncode == 2
    assert "the following arguments are required: command" in run.stderr
    assert "Traceback" not in run.stderr


def _path_without_rust():
    """PATH less every directory holding cargo or rustc."""
    keep = [
        d
        for d in os.environ.get("PATH", "").split(os.pathsep)
        if d and not any(shutil.which(tool, path=d) for tool in ("cargo", "rustc"))
    ]
    return os.pathsep.join(keep)


def _pip_install_without_rust(tmp_path, **env):
    """`pip install .` of the source tree on a PATH without cargo or rustc.

    --dry-run: the build backend fails while preparing the metadata, before
    anything could be installed here.
    """
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("CARGO", "RUSTUP"))}
    clean.update(PATH=_path_without_rust(), XDG_CACHE_HOME=str(tmp_path / "cache"), **env)
    assert shutil.which("cargo", path=clean["PATH"]) is None
    run = _run(
        sys.executable, "-m", "pip", "install", "--dry-run", "--no-deps", str(SOURCE), env=clean
    )
    assert run.returncode != 0
    return run.stdout + run.stderr


@needs_source
def test_pip_install_without_rust_names_cargo_and_rustup(tmp_path):
    # MATURIN_NO_INSTALL_RUST: maturin fails instead of downloading a toolchain (README).
    out = _pip_install_without_rust(tmp_path, MATURIN_NO_INSTALL_RUST="1")
    assert "Cargo, the Rust package manager, is not installed or is not on PATH" in out
    assert "https://rustup.rs" in out


@needs_source
def test_pip_install_without_rust_offline_says_rust_is_missing(tmp_path):
    # By default maturin downloads rustup and a toolchain; offline, that download
    # fails. Port 9 on loopback (discard) stands for an unreachable server.
    unreachable = "http://127.0.0.1:9"
    out = _pip_install_without_rust(
        tmp_path, RUSTUP_UPDATE_ROOT=unreachable, RUSTUP_DIST_SERVER=unreachable
    )
    assert "Rust not found, installing into a temporary directory" in out
    assert f"Downloading rustup-init from {unreachable}/" in out


# The field, its gradient and the danger vector of a 7-link chain at 5,000
# points, and a single call, as SHA-256 digests of their bits.
_ISA_SCRIPT = """
import hashlib
import numpy as np
import dangerfield as df

rng = np.random.default_rng(13)
joints = np.cumsum(rng.uniform(-0.3, 0.3, size=(8, 3)), axis=0)
vel = rng.normal(size=(8, 3))
links = joints[:-1], vel[:-1], joints[1:], vel[1:]
points = rng.uniform(-1.5, 1.5, size=(5000, 3))
results = [
    df.cumulative_field(points, *links, k1=1.5, k2=0.2, gamma=2.0),
    *df.cumulative_field_gradient(points, *links),
    df.danger_vector(points, *links),
    df.cumulative_field(points[0], *links),
    df.cumulative_field(points[:2], *links),
]
print(" ".join(hashlib.sha256(np.ascontiguousarray(r).tobytes()).hexdigest() for r in results))
"""


@pytest.mark.skipif(shutil.which("qemu-x86_64") is None, reason="needs qemu-user (qemu-x86_64)")
@pytest.mark.parametrize(
    "cpu",
    [
        "Nehalem",  # no AVX: the baseline code (SSE2 value lanes, the scalar gradient)
        "Haswell",  # AVX2, no AVX-512
    ],
)
def test_same_bits_on_a_cpu_without_avx512_or_avx(cpu):
    """On an emulated older CPU the extension imports, picks the lanes that CPU
    has (qemu faults on any instruction the CPU model lacks) and gives the bits
    of this machine's widest lanes."""
    native = _run(sys.executable, "-c", _ISA_SCRIPT)
    assert native.returncode == 0, native.stderr
    # Without the host's OpenBLAS core type, if one is set (OPENBLAS_CORETYPE=Haswell
    # on some machines): numpy's OpenBLAS would run that core's code on the emulated
    # CPU, which lacks it, and numpy's import die of an illegal instruction.
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    emulated = _run("qemu-x86_64", "-cpu", cpu, sys.executable, "-c", _ISA_SCRIPT, env=env)
    assert emulated.returncode == 0, emulated.stderr[-2000:]
    assert emulated.stdout == native.stdout
