"""No silent data loss (issue 13, items 3 and 4): sweeps killed hard, damaged files.

Every run here is the 80-grain heap of tests/data/resume.toml (about 3 s a run).
"""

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

from .conftest import DATA, lock_holder, wait_for

RESUME = DATA / "resume.toml"
# resume.toml as the [base] of a sweep file: the points have its configuration.
SWEEP = "".join(
    ("[base." + line[1:] if line.startswith("[") else line) + "\n"
    for line in RESUME.read_text().splitlines()
    if not line.startswith("#")
)
ONE_POINT = SWEEP + '[axes]\n"protocol.theta" = [34.0]\n'


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        # the run's pictures are tested in test_api.py (a sweep's points draw none)
        [sys.executable, "-m", "lammps_heap", *args, "--quiet",
         *(["--no-figures"] if args[0] == "run" else [])],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip


def _block_steps(path: Path, kind: str) -> list[int]:
    return [s for s, _ in split_blocks(path.read_text(), kind)[1]]


def _measuring(run_dir: Path) -> bool:
    state = rundir.read_json(run_dir / "state.json")
    return bool(state) and state.get("stage") == "measure" and state.get("step", 0) > 220_000


def _snapshot(run_dir: Path) -> dict[str, tuple[int, int]]:
    """Size and mtime of every file but the lock (whoever takes the lock writes its pid)."""
    return {
        p.name: (p.stat().st_size, p.stat().st_mtime_ns)
        for p in run_dir.iterdir()
        if p.name != rundir.LOCK
    }


def _same_as_straight(out: Path, straight: Path) -> None:
    summary = rundir.read_json(out / "summary.json")
    ref = rundir.read_json(straight / "summary.json")
    assert summary["status"] == "done", summary["message"]
    assert summary["steps"] == ref["steps"]
    for name, kind in rundir.BLOCK_FILES.items():
        assert (out / name).exists() == (straight / name).exists(), name
        if (straight / name).exists():  # contacts.dump: only with output.contacts
            assert _block_steps(out / name, kind) == _block_steps(straight / name, kind), name
    monitor = (out / "monitor.csv").read_text().splitlines()
    assert len(monitor) == len((straight / "monitor.csv").read_text().splitlines())


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("straight") / "run"
    result = _cli("run", str(RESUME), "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A run kill -9'd in its averaging window, with two checkpoints: copy it per test."""
    out = tmp_path_factory.mktemp("killed") / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "run", str(RESUME), "--out", str(out), "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_for(lambda: _measuring(out), what="the averaging window")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert len(list(rundir.iter_checkpoints(out))) == 2
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


# ------------------------------------------------------------------------- item 4
@pytest.mark.slow
@pytest.mark.lammps
def test_a_truncated_newest_checkpoint_falls_back_to_the_older_one(killed, straight, tmp_path):
    out = _copy(killed, tmp_path / "run")
    (newest, path), (older, _) = list(rundir.iter_checkpoints(out))
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    result = _cli("run", "--resume", str(out))
    assert result.returncode == 0, result.stderr
    _same_as_straight(out, straight)
    log = (out / "run.log").read_text()
    assert f"checkpoint.{newest}.restart is damaged" in log
    assert f"resumed at step {older}" in log
    assert f"checkpoint.{newest}.restart is damaged" in result.stderr
    # set aside, not deleted
    assert (out / f"checkpoint.{newest}.restart.damaged").exists()


@pytest.mark.parametrize("damage", ["deleted", "truncated", "wrong_shape"])
@pytest.mark.slow
@pytest.mark.lammps
def test_a_damaged_state_json_resumes_from_the_checkpoint_records(
    killed, straight, tmp_path, damage
):
    out = _copy(killed, tmp_path / "run")
    state = out / "state.json"
    step = rundir.read_json(state)["step"]
    if damage == "deleted":
        state.unlink()
    elif damage == "truncated":
        state.write_text(state.read_text()[:40])
    else:
        state.write_text('{"checkpoint": [1, 2], "stage": null}\n')
    result = _cli("run", "--resume", str(out))
    assert result.returncode == 0, result.stderr
    _same_as_straight(out, straight)
    log = (out / "run.log").read_text()
    assert "state.json" in log and f"resumed at step {step}" in log


@pytest.mark.slow
@pytest.mark.lammps
def test_no_readable_checkpoint_refuses_and_deletes_nothing(killed, tmp_path):
    out = _copy(killed, tmp_path / "run")
    (out / "state.json").unlink()
    for _, path in rundir.iter_checkpoints(out):
        path.write_bytes(b"")
    before = _snapshot(out)
    result = _cli("run", "--resume", str(out))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "no readable checkpoint" in result.stderr and "--force" in result.stderr
    after = _snapshot(out)
    assert set(after) == set(before) and after["profiles.dat"] == before["profiles.dat"]


@pytest.mark.lammps
def test_a_finished_run_with_damaged_state_and_summary_is_not_rerun(straight, tmp_path):
    out = _copy(straight, tmp_path / "run")
    for name in ("summary.json", "state.json"):
        (out / name).write_text((out / name).read_text()[:25])
    before = _snapshot(out)
    result = _cli("run", "--resume", str(out))
    assert result.returncode == 2
    assert "finished" in result.stderr and "summary.json" in result.stderr
    assert _snapshot(out) == before
    # In a sweep the point is reported damaged, not run again.
    sweep_file = tmp_path / "one.toml"
    sweep_file.write_text(ONE_POINT)
    sweep = sw.load_sweep(sweep_file)
    store = tmp_path / "store"
    point = _copy(out, store / "points" / sweep.points[0].key)
    before = _snapshot(point)
    report = sw.run_sweep(sweep, store, workers=1, quiet=True, figures=False)
    assert report.ran == 0 and report.exit_code == 1
    assert report.status[sweep.points[0].key] == "damaged"
    entry = json.loads((store / "index.json").read_text())["points"][0]
    assert entry["status"] == "damaged" and "summary.json" in entry["message"]
    after = _snapshot(point)
    assert {k: v for k, v in after.items() if k != "point.json"} == {
        k: v for k, v in before.items() if k != "point.json"
    }


# ------------------------------------------------------------------------- item 3
def test_a_rerun_leaves_a_point_that_is_still_running_alone(tmp_path, monkeypatch):
    sweep_file = tmp_path / "one.toml"
    sweep_file.write_text(ONE_POINT)
    sweep = sw.load_sweep(sweep_file)
    out = tmp_path / "store"
    sw.prepare_store(sweep, out)
    point = sw.point_dir(out, sweep.points[0])
    (point / "summary.json").write_text('{"status": "interrupted"}\n')
    (point / "state.json").write_text('{"checkpoint": 20000, "step": 20000}\n')
    holder = lock_holder(point)
    try:
        before = _snapshot(point)
        jobs, status = sw.plan_jobs(sweep, out, retry_failed=True)
        assert jobs == [] and status[sweep.points[0].key] == "running"
        report = sw.run_sweep(sweep, out, workers=1, quiet=True, figures=False)
        assert report.ran == 0 and report.exit_code == 130
        entry = json.loads((out / "index.json").read_text())["points"][0]
        assert entry["status"] == "running" and f"pid {holder.pid}" in entry["message"]
        # The task itself, were it scheduled, waits for the lock and then leaves it alone.
        monkeypatch.setattr(sw.execution, "LOCK_WAIT_S", 0.5)
        result = sw.run_point_task(str(point), sweep.points[0].key, "sweep-x", False)
        assert result["status"] == "running"
        assert _snapshot(point) == before
    finally:
        holder.kill()
        holder.wait()


def _run_processes(run_dir: Path) -> list:
    import psutil

    found = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        cmd = proc.info["cmdline"] or []
        if "lammps_heap" in cmd and "run" in cmd and any(str(run_dir) in c for c in cmd):
            found.append(proc)
    return found


def _start_sweep(sweep_file: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "sweep", str(sweep_file), "--out", str(out),
         "--workers", "1", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.lammps
def test_kill_9_of_a_sweep_stops_its_points_and_a_rerun_resumes_them(straight, tmp_path):
    sweep_file = tmp_path / "one.toml"
    sweep_file.write_text(ONE_POINT)
    out = tmp_path / "store"
    proc = _start_sweep(sweep_file, out)
    point = out / "points" / sw.load_sweep(sweep_file).points[0].key
    try:
        wait_for(lambda: _measuring(point), what="the averaging window")
        assert len(_run_processes(point)) == 1
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    # The point's process goes with its sweep: it checkpoints and stops.
    wait_for(lambda: not _run_processes(point) and not rundir.is_locked(point), timeout=60,
              what="the point's process to stop")  # fmt: skip
    summary = rundir.read_json(point / "summary.json")
    assert summary["status"] == "interrupted", summary
    stopped_at = rundir.read_json(point / "state.json")["step"]
    assert stopped_at < 300_000
    result = _cli("sweep", str(sweep_file), "--out", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert f"resumed at step {stopped_at}" in (point / "run.log").read_text()
    _same_as_straight(point, straight)


@pytest.mark.slow
@pytest.mark.lammps
def test_kill_9_of_a_point_process_resumes_from_its_checkpoint(straight, tmp_path):
    # Two points on one worker: the one killed resumes later, the other one still runs.
    sweep_file = tmp_path / "two.toml"
    sweep_file.write_text(SWEEP + '[axes]\n"protocol.theta" = [34.0, 30.0]\n')
    out = tmp_path / "store"
    proc = _start_sweep(sweep_file, out)
    points = [sw.point_dir(out, p) for p in sw.load_sweep(sweep_file).points]
    victim: list[Path] = []

    def one_measuring() -> bool:
        victim[:] = [p for p in points if _measuring(p) and _run_processes(p)][:1]
        return bool(victim)

    try:
        wait_for(one_measuring, what="a point's averaging window")
        (killed,) = _run_processes(victim[0])
        killed.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    point, other = victim[0], next(p for p in points if p != victim[0])
    assert proc.returncode == 130, err  # not finished, resumable
    index = {e["hash"]: e for e in json.loads((out / "index.json").read_text())["points"]}
    assert index[point.name]["status"] == "interrupted"
    assert index[other.name]["status"] == "done"  # a point killed outright costs itself only
    summary = rundir.read_json(point / "summary.json")
    assert summary["status"] == "interrupted" and "SIGKILL" in summary["message"]
    stopped_at = rundir.read_json(point / "state.json")["step"]
    result = _cli("sweep", str(sweep_file), "--out", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert f"resumed at step {stopped_at}" in (point / "run.log").read_text()
    _same_as_straight(point, straight)


@pytest.mark.lammps
def test_a_failed_point_killed_with_a_checkpoint_is_resumed_by_retry_failed(killed, tmp_path):
    # What older versions recorded for a point whose process was killed: failed.
    sweep_file = tmp_path / "one.toml"
    sweep_file.write_text(ONE_POINT)
    sweep = sw.load_sweep(sweep_file)
    out = tmp_path / "store"
    point = _copy(killed, out / "points" / sweep.points[0].key)
    summary = {"status": "failed", "message": "the run process was killed by SIGSEGV",
               "lammps_message": "", "returncode": -11}  # fmt: skip
    (point / "summary.json").write_text(json.dumps(summary))
    jobs, status = sw.plan_jobs(sweep, out, retry_failed=False)
    assert jobs == [] and status[sweep.points[0].key] == "failed"
    jobs, _ = sw.plan_jobs(sweep, out, retry_failed=True)
    assert [j.resume for j in jobs] == [True]
    assert sw.point_command(point, retry_failed=True)[3:6] == ["run", "--resume", str(point)]
    # a LAMMPS error is rerun from scratch (resuming would meet it again)
    summary.update(message="LAMMPS failed", lammps_message="ERROR: Lost atoms")
    (point / "summary.json").write_text(json.dumps(summary))
    jobs, _ = sw.plan_jobs(sweep, out, retry_failed=True)
    assert [j.resume for j in jobs] == [False]
    assert "--force" in sw.point_command(point, retry_failed=True)


def test_run_point_process_keeps_the_summary_of_a_live_point(tmp_path):
    (tmp_path / "summary.json").write_text('{"status": "interrupted", "message": "earlier"}\n')
    holder = lock_holder(tmp_path)
    try:
        refused = [sys.executable, "-c", "import sys; sys.exit(2)"]
        result = sw.run_point_process(refused, str(tmp_path), "abc", "sweep-live")
        assert result["status"] == "running"
        assert rundir.read_json(tmp_path / "summary.json")["message"] == "earlier"
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow
def test_a_point_process_dies_with_its_parent(tmp_path):
    # The parent (standing in for a Dask worker) starts a point process, then is killed.
    code = (
        "import sys, time\nfrom lammps_heap import sweep as sw\n"
        "sleeper = [sys.executable, '-c', 'import time; time.sleep(120)']\n"
        "sw.run_point_process(sleeper, sys.argv[1], 'abc', 'sweep-1')\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)])
    import psutil

    def child() -> list:
        try:
            return psutil.Process(parent.pid).children()
        except psutil.NoSuchProcess:
            return []

    wait_for(lambda: bool(child()), what="the point process")
    (grandchild,) = child()
    assert os.getpgid(grandchild.pid) == grandchild.pid  # its own process group
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    _, alive = psutil.wait_procs([grandchild], timeout=30)
    assert alive == []


# ------------------------------------------------------------------------- item 5
@pytest.mark.lammps
def test_a_bed_that_takes_every_grain_fails_the_run_instead_of_reporting_a_flow(tmp_path):
    # Load-time rules refuse such a configuration (tests/test_clean_errors.py); the engine
    # still checks what the glue stage did, for a configuration built around them.
    from lammps_heap import engine
    from lammps_heap.config import load_config

    from .conftest import TINY

    config = load_config(TINY)
    object.__setattr__(config.protocol, "bed_tolerance", 100.0)  # past the validation
    rundir.prepare_run_dir(config, tmp_path, force=False)
    summary = engine.HeapRun(config, tmp_path).execute()
    assert summary["status"] == "failed"
    assert "the bed took all 80 grains" in summary["message"]
    assert "tilt" not in summary["timings"]["stages"]


@pytest.mark.slow
@pytest.mark.lammps
def test_kill_9_of_a_sweep_while_its_pile_settles_resumes_the_pile(straight, tmp_path):
    # Two angles of one pile: the sweep settles it once, in piles/<key>; killed then, the
    # pile checkpoints and stops, and a rerun resumes the pile and then runs both points.
    # The settled-energy check is off (SWEEP ends in [base.steady]): a pile resumed
    # midway is another trajectory of the tiny pile, and one resumed at step 44000 was
    # still at 0.30 m g d a grain after the 160000 steps (limit 0.1).
    sweep_file = tmp_path / "two.toml"
    sweep_file.write_text(SWEEP + 'settled_energy = 0.0\n[axes]\n"protocol.theta" = [34.0, 30.0]\n')
    sweep = sw.load_sweep(sweep_file)
    out = tmp_path / "store"
    proc = _start_sweep(sweep_file, out)

    def settling() -> bool:
        states = list((out / "piles").glob("*/state.json"))
        state = rundir.read_json(states[0]) if states else None
        return bool(state) and state["stage"] == "settle" and state["step"] >= 40_000

    try:
        wait_for(settling, what="the pile's settle")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    (pile,) = (out / "piles").iterdir()
    wait_for(lambda: not _run_processes(pile) and not rundir.is_locked(pile), timeout=60,
              what="the pile's process to stop")  # fmt: skip
    assert rundir.read_json(pile / "summary.json")["status"] == "interrupted"
    stopped_at = rundir.read_json(pile / "state.json")["step"]
    assert stopped_at < 160_000
    points = [out / "points" / p.key for p in sweep.points]
    assert not any((p / "state.json").exists() for p in points)  # none had started
    result = _cli("sweep", str(sweep_file), "--out", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert f"resumed at step {stopped_at}" in (pile / "run.log").read_text()
    assert rundir.read_json(pile / "summary.json")["status"] == "settled"
    assert [p.name for p in (out / "piles").iterdir()] == [pile.name]
    for point in points:
        summary = rundir.read_json(point / "summary.json")
        assert summary["status"] == "done" and summary["settled_in"] == f"piles/{pile.name}"
    # the 34-degree point has every block, sample and monitor line of a straight run
    _same_as_straight(points[0], straight)
