"""Sweeps on a real Dask cluster (issue 13, item 7): a `dask scheduler` and a `dask worker
--nworkers 2` started here on 127.0.0.1, the store on a path both see; a worker killed
mid-point loses nothing. And the SLURM example renders its job script (dask-jobqueue)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from lammps_heap import rundir
from lammps_heap import sweep as sw
from lammps_heap.outputs import split_blocks

from .conftest import DATA, wait_for

BIN = Path(sys.executable).parent
RESUME = DATA / "resume.toml"
EXAMPLES = Path(__file__).parent.parent / "examples"
# resume.toml as the base of a two-point sweep (about 3 s a point).
SWEEP = (
    "".join(
        ("[base." + line[1:] if line.startswith("[") else line) + "\n"
        for line in RESUME.read_text().splitlines()
        if not line.startswith("#")
    )
    + '[axes]\n"protocol.theta" = [34.0, 30.0]\n'
)


def _start(args: list[str], cwd: Path, log: Path) -> subprocess.Popen:
    """A cluster process in its own session (so that the test can stop all of it)."""
    cwd.mkdir(parents=True, exist_ok=True)
    handle = open(log, "w")  # noqa: SIM115 - kept open for the life of the process
    return subprocess.Popen(args, cwd=cwd, stdout=handle, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)  # fmt: skip


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and a `dask worker --nworkers 2` (single-threaded workers), each in
    its own directory; yields the scheduler address and the `dask worker` process."""
    from dask.distributed import Client

    file = tmp_path / "scheduler.json"
    scheduler = _start(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(file)],
        tmp_path / "scheduler", tmp_path / "scheduler.log",
    )  # fmt: skip
    workers = None
    try:
        wait_for(lambda: rundir.read_json(file) is not None, 60, "the scheduler")
        address = rundir.read_json(file)["address"]
        workers = _start(
            [str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1",
             "--no-dashboard", "--host", "127.0.0.1", "--local-directory",
             str(tmp_path / "workers")],
            tmp_path / "workers", tmp_path / "workers.log",
        )  # fmt: skip
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
        yield address, workers
    finally:
        if workers is not None:
            _stop(workers)
        _stop(scheduler)


def _run_process(run_dir: Path):
    import psutil

    for proc in psutil.process_iter(["pid", "cmdline"]):
        cmd = proc.info["cmdline"] or []
        if "lammps_heap" in cmd and "run" in cmd and any(str(run_dir) in c for c in cmd):
            return proc
    return None


def _blocks(path: Path, kind: str) -> list[int]:
    return [s for s, _ in split_blocks(path.read_text(), kind)[1]]


@pytest.mark.lammps
@pytest.mark.slow
def test_a_sweep_on_a_real_scheduler_survives_a_worker_killed_mid_point(cluster, tmp_path):
    import psutil

    address, workers = cluster
    sweep_file = tmp_path / "two.toml"
    sweep_file.write_text(SWEEP)
    store = tmp_path / "shared" / "store"  # the path every worker sees
    sweep = sw.load_sweep(sweep_file)
    victim_dir = sw.point_dir(store, sweep.points[0])
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "sweep", str(sweep_file), "--out", str(store),
         "--scheduler", address, "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:

        def measuring() -> bool:
            state = rundir.read_json(victim_dir / "state.json") or {}
            return state.get("stage") == "measure" and _run_process(victim_dir) is not None

        wait_for(measuring, 180, "the point's averaging window")
        worker = _run_process(victim_dir).parent()  # the Dask worker process running it
        family = psutil.Process(workers.pid).children(recursive=True)
        assert worker.pid in [p.pid for p in family]  # one of the workers started here
        worker.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    index = json.loads((store / "index.json").read_text())
    assert [p["status"] for p in index["points"]] == ["done", "done"]
    # The killed point was rescheduled and went on from its checkpoint: nothing lost.
    log = (victim_dir / "run.log").read_text()
    assert "resumed at step" in log
    attempts = [line for line in (victim_dir / sw.CHILD_LOG).read_text().splitlines()
                if line.startswith("# ")]  # fmt: skip
    assert len(attempts) == 2 and "--resume" in attempts[1]
    summary = rundir.read_json(victim_dir / "summary.json")
    assert summary["status"] == "done" and summary["steps"]["final"] == 300_000
    for name, kind in rundir.BLOCK_FILES.items():  # resume.toml writes contacts.dump too
        steps = _blocks(victim_dir / name, kind)
        assert steps == sorted(set(steps)), name  # no block twice, none lost below
    assert _blocks(victim_dir / "profiles.dat", "ave_chunk") == list(range(162_000, 300_001, 2000))
    assert (store / "results.csv").exists()


def test_the_slurm_example_renders_a_job_script(tmp_path):
    pytest.importorskip("dask_jobqueue")
    sys.path.insert(0, str(EXAMPLES))
    try:
        import slurm_cluster
    finally:
        sys.path.remove(str(EXAMPLES))
    script = slurm_cluster.job_script(
        ranks=4, memory="8GB", walltime="12:00:00", python="/opt/venv/bin/python",
        account="granular",
    )  # fmt: skip
    assert script.startswith("#!/usr/bin/env bash")
    assert "#SBATCH --cpus-per-task=4" in script
    assert "#SBATCH -t 12:00:00" in script and "#SBATCH -A granular" in script
    assert "/opt/venv/bin/python -m distributed.cli.dask_worker" in script
    assert "--nthreads 1" in script  # one point at a time per job
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / "slurm_cluster.py"), "--print-job-script", "--ranks",
         "2"], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "#SBATCH --cpus-per-task=2" in result.stdout
