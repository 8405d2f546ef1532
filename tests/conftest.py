from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
TINY = DATA / "tiny.toml"
# A two-point sweep of the tiny heap (80 grains, 10 d), for tests that need a sweep file.
TINY_SWEEP = """
[base.grains]
count = 80
[base.geometry]
length = 10.0
[axes]
protocol.theta = [30.0, 34.0]
"""


def wait_for(predicate: Callable[[], bool], timeout: float = 120.0, what: str = "") -> None:
    """Poll ``predicate`` every 50 ms until it is true; AssertionError after ``timeout`` s."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what or 'the condition'}")


@pytest.fixture
def tiny_config_path() -> Path:
    return TINY


def lmp_executable() -> str:
    """The wheel's ``lmp`` beside this Python (the console script the README uses)."""
    here = Path(sys.executable).parent / "lmp"
    found = str(here) if here.exists() else shutil.which("lmp")
    if found is None:  # the wheel is a hard dependency: a missing lmp is a broken install
        raise RuntimeError("the lammps wheel's lmp console script is not installed")
    return found


def run_lmp(deck: Path, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run a deck with a stock ``lmp -in`` in ``cwd``, as a user would."""
    env = dict(os.environ)
    env.pop("OMP_NUM_THREADS", None)
    return subprocess.run(
        [lmp_executable(), "-in", str(deck)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


# Below a flowing layer whose V_x is 1 at y = 40 d, V_x = 2% of it at Y_CREEP_TOP = 30 d; the
# creep has lambda = 2 d for its first three decades, then 8 d down to the bed.
Y_CREEP_TOP = 30.0


def two_exponential_creep(y: np.ndarray) -> np.ndarray:
    """V_x(y) of that profile (exact: test data for the creep windows)."""
    y_b = Y_CREEP_TOP - 3 * np.log(10) * 2.0  # three decades of lambda = 2 below the top
    rise = np.log(50.0) / 10.0
    log_v = np.where(y >= Y_CREEP_TOP, np.log(0.02) + (y - Y_CREEP_TOP) * rise,
                     np.log(0.02) + (y - Y_CREEP_TOP) / 2)  # fmt: skip
    log_v = np.where(y < y_b, np.log(0.02) + (y_b - Y_CREEP_TOP) / 2.0 + (y - y_b) / 8.0, log_v)
    return np.exp(log_v)
