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


def lock_holder(run_dir: Path) -> subprocess.Popen:
    """Another process that holds ``run_dir``'s lock (for two minutes, or until killed)."""
    code = (
        "import sys, time\nfrom lammps_heap import rundir\n"
        "with rundir.locked(sys.argv[1]):\n    print('locked', flush=True)\n    time.sleep(120)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(run_dir)], stdout=subprocess.PIPE,
                            text=True)  # fmt: skip
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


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


# ------------------------------------------------------------------ markers that are true
# A test that starts LAMMPS must be marked `lammps`, and one marked `lammps` must start it
# or use a fixture that did: checked on every test (a wrong marker fails it). A start is
# certain when the lammps module opens in this process, when a child runs lmp or mpiexec,
# and when a sweep run from here ran points (its workers start the runs in processes of
# their own). A child that may start one (`lammps-heap` or `python -m lammps_heap` run,
# sweep, resume, crosscheck; a Python script that calls run_point or run_sweep) counts for
# a marked test, not against an unmarked one: it may stop at a bad input before LAMMPS.
_CERTAIN: list[str] = []
_POSSIBLE: list[str] = []
_FIXTURES_THAT_RAN_LAMMPS: set[str] = set()
_HEAP_WORDS = ("run", "sweep", "resume", "crosscheck")


def lammps_start(args: object) -> str | None:
    """ "certain", "possible" or None: whether a command line starts a LAMMPS run."""
    words = [str(a) for a in args] if isinstance(args, list | tuple) else str(args).split()
    if not words:
        return None
    if Path(words[0]).name in ("lmp", "mpiexec", "mpirun"):
        return "certain"
    text = " ".join(words)
    if ("lammps_heap" in text or "lammps-heap" in text) and any(w in _HEAP_WORDS for w in words):
        return "possible"
    for word in words[1:3]:
        if word.endswith(".py") and Path(word).is_file():
            script = Path(word).read_text(errors="replace")
            if "run_point" in script or "run_sweep" in script:
                return "possible"
    return None


def _counts() -> tuple[int, int]:
    return len(_CERTAIN), len(_POSSIBLE)


def pytest_configure(config: pytest.Config) -> None:
    import lammps

    import lammps_heap.api
    import lammps_heap.sweep
    import lammps_heap.sweep.execution

    original_popen = subprocess.Popen.__init__

    def popen(self, args, *rest, **kwargs):  # type: ignore[no-untyped-def]
        kind = lammps_start(args)
        if kind is not None:
            (_CERTAIN if kind == "certain" else _POSSIBLE).append(str(args))
        return original_popen(self, args, *rest, **kwargs)

    subprocess.Popen.__init__ = popen  # type: ignore[method-assign]
    original_init = lammps.lammps.__init__

    def init(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        _CERTAIN.append("lammps module")
        return original_init(self, *args, **kwargs)

    lammps.lammps.__init__ = init  # type: ignore[method-assign]
    original_sweep = lammps_heap.sweep.execution.run_sweep

    def run_sweep(*args, **kwargs):  # type: ignore[no-untyped-def]
        report = original_sweep(*args, **kwargs)
        if report.ran:
            _CERTAIN.append(f"a sweep that ran {report.ran} points")
        return report

    for module in (lammps_heap.sweep.execution, lammps_heap.sweep, lammps_heap.api):
        if getattr(module, "run_sweep", None) is original_sweep:
            module.run_sweep = run_sweep  # type: ignore[attr-defined]


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef, request):  # type: ignore[no-untyped-def]
    before = _counts()
    try:
        return (yield)
    finally:
        if _counts() != before:
            _FIXTURES_THAT_RAN_LAMMPS.add(fixturedef.argname)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):  # type: ignore[no-untyped-def]
    certain, possible = _counts()
    result = yield  # a failing test raises here, and its own failure is what is reported
    started = len(_CERTAIN) > certain
    maybe = started or len(_POSSIBLE) > possible
    uses = _FIXTURES_THAT_RAN_LAMMPS & set(getattr(item, "fixturenames", ()))
    marked = item.get_closest_marker("lammps") is not None
    if started and not marked:
        raise AssertionError(f"{item.nodeid} starts LAMMPS: mark it @pytest.mark.lammps")
    if marked and not (maybe or uses):
        raise AssertionError(
            f"{item.nodeid} is marked lammps but neither it nor its fixtures start LAMMPS"
        )
    return result


# ------------------------------------------------------------------ the serial part
# Slow tests that time signals, kills and locks run in one process (the slow tier's
# second half, `-m "slow and serial" -n 0`): a second worker on the other core would make
# their timings flaky. They are the slow tests of SERIAL_FILES and those elsewhere whose
# names say they interrupt, kill or lock. The rest of the slow tier runs on two workers.
SERIAL_FILES = (
    "test_clean_errors.py", "test_dask_cluster.py", "test_lock.py", "test_reliability.py",
)  # fmt: skip
SERIAL_WORDS = ("interrupt", "kill", "ctrl_c", "signal", "lock")


def is_serial(item: pytest.Item) -> bool:
    return item.path.name in SERIAL_FILES or any(w in item.name for w in SERIAL_WORDS)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("slow") and is_serial(item):
            item.add_marker(pytest.mark.serial)
