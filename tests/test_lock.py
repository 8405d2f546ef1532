"""One writer per run directory: an OS-level lock held for a run's lifetime."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lammps_heap import rundir
from lammps_heap.errors import RunDirError, RunInProgress

from .conftest import TINY

HOLD = (
    "import sys, time\n"
    "from lammps_heap import rundir\n"
    "with rundir.locked(sys.argv[1]):\n"
    "    print('locked', flush=True)\n"
    "    time.sleep(60)\n"
)


def _holder(run_dir: Path) -> subprocess.Popen:
    """A process that holds ``run_dir``'s lock until killed."""
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    with rundir.locked(tmp_path / "run") as path:
        assert rundir.is_locked(path)
        with pytest.raises(RunInProgress) as info, rundir.locked(path):
            pass
        assert info.value.pid == os.getpid()
        assert f"run in progress (pid {os.getpid()})" in str(info.value)
    assert not rundir.is_locked(tmp_path / "run")
    with rundir.locked(tmp_path / "run"):  # free again once released
        pass


def test_the_lock_dies_with_its_holder_however_it_dies(tmp_path):
    proc = _holder(tmp_path / "run")
    try:
        assert rundir.is_locked(tmp_path / "run")
        assert rundir.lock_holder(tmp_path / "run") == proc.pid
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not rundir.is_locked(tmp_path / "run")


def test_a_resume_needs_an_existing_directory_and_a_file_is_not_one(tmp_path):
    with (
        pytest.raises(RunDirError, match="no such run directory"),
        rundir.locked(tmp_path / "missing", create=False),
    ):
        pass
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunDirError, match="not a directory"), rundir.locked(tmp_path / "file"):
        pass


@pytest.mark.lammps
@pytest.mark.slow
def test_run_and_resume_into_a_live_run_are_refused_and_touch_nothing(tmp_path):
    out = tmp_path / "run"
    proc = _holder(out)
    (out / "config.toml").write_text("# the live run's\n")
    try:
        for args in (
            [str(TINY), "--out", str(out)],
            [str(TINY), "--out", str(out), "--force"],
            ["--resume", str(out)],
        ):
            result = subprocess.run(
                [sys.executable, "-m", "lammps_heap", "run", *args, "--quiet", "--no-figures"],
                capture_output=True, text=True, timeout=120,
            )  # fmt: skip
            assert result.returncode == 2, result.stderr
            assert f"run in progress (pid {proc.pid})" in result.stderr
            assert "Traceback" not in result.stderr
        assert (out / "config.toml").read_text() == "# the live run's\n"
        assert sorted(p.name for p in out.iterdir()) == ["config.toml", "run.lock"]
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.lammps
@pytest.mark.slow
def test_two_runs_started_together_give_one_run_and_one_refusal(tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "lammps_heap",
        "run",
        str(TINY),
        "--out",
        str(out),
        "--quiet",
        "--no-figures",
    ]
    # A longer settle keeps the first run alive while the second one starts up.
    first = subprocess.Popen(
        [*cmd, "--set", "protocol.settle_steps=1000000"], stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 60
    while not rundir.is_locked(out) and time.monotonic() < deadline:
        time.sleep(0.02)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    _, first_err = first.communicate(timeout=600)
    assert first.returncode == 0, first_err
    assert second.returncode == 2
    assert f"run in progress (pid {first.pid})" in second.stderr
