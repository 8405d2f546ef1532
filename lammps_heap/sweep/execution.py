"""Running a sweep's points: one ``python -m lammps_heap run`` process per point, as a
Dask task (a LocalCluster on this machine's cores, or an existing scheduler), so that a
LAMMPS crash costs one point; then the results and the figures.

The same contract for every backend (after MDAnalysis's analysis backends): a task gets a
point's run directory and runs what that directory calls for (lammps_heap.sweep.store).
"""

from __future__ import annotations

import logging
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lammps_heap import rundir
from lammps_heap._children import die_with_parent
from lammps_heap._mpi import auto_ranks, free_cores
from lammps_heap.engine.reporters import progress_bar, progress_wanted
from lammps_heap.errors import ConfigError, LammpsHeapError, RunInProgress, spell
from lammps_heap.sweep.figures import plot_sweep
from lammps_heap.sweep.grid import Sweep
from lammps_heap.sweep.results import analyse_point, gather_results
from lammps_heap.sweep.store import (
    CHILD_LOG,
    FINISHED_OK,
    PILES_DIR,
    Job,
    PileJob,
    adopt_older_points,
    fail_from_pile,
    pile_command,
    plan_jobs,
    plan_piles,
    point_command,
    prepare_store,
    retry_from_checkpoint,
    seeded_command,
    starts_from_zero,
    stored,
    write_index,
)

logger = logging.getLogger(__name__)

STOP_GRACE_S = 300.0  # after Ctrl-C: how long running points get to checkpoint and stop
# A task that finds its point locked (a previous attempt whose worker died, checkpointing
# on its SIGTERM) waits this long for it, then leaves the point alone.
LOCK_WAIT_S = 300.0
POLL_S = 0.5
STATUS_POLL_S = 5.0  # how often the index learns which points run and which queue
# The LocalCluster's settings. A saturation of 1 keeps queued points on the scheduler, not
# behind a long point. The rest quiet Dask's own clocks while a point runs for half an
# hour: with its defaults (an event-loop tick every 20 ms in every server, a statistical
# profiler every 10 ms in the worker, the dashboard) the sweep's own processes took 10 % of
# a core from the points' LAMMPS, 3 % with these (benchmarks/bench.py dask-idle).
QUIET_DASK = {
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.profile.enabled": False,
}
# Signals with which a run process is killed from outside (not a crash of its own).
KILLS = (signal.SIGKILL, signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


# In each worker process: the run processes it started (key -> Popen) and the sweeps told
# to stop, so that a stop request reaches the running points and no new one starts.
_CHILDREN: dict[str, subprocess.Popen] = {}
_ACTIVE: set[str] = set()  # points whose task is running (the run, then its analysis)
_STOPPING: set[str] = set()
_LOCK = threading.Lock()


def _wait_for_lock(path: Path, key: str, sweep_id: str) -> dict | None:
    """Wait for ``path`` to be free (a previous attempt whose worker died checkpoints on
    the SIGTERM it got): None once it is, else the task's result (the sweep was stopped,
    or the directory is still locked after LOCK_WAIT_S: left alone)."""
    deadline = time.monotonic() + LOCK_WAIT_S
    while rundir.is_locked(path):
        with _LOCK:
            if sweep_id in _STOPPING:
                return {"key": key, "status": "not_started", "message": "the sweep was stopped"}
        if time.monotonic() > deadline:
            found = rundir.inspect(path, verify=False)
            return {"key": key, "status": found.status, "message": found.note}
        time.sleep(min(POLL_S, LOCK_WAIT_S))
    return None


def run_point_task(
    run_dir: str, key: str, sweep_id: str, retry_failed: bool, ranks: int = 1,
    pile: str | None = None, pile_result: dict | None = None,
) -> dict:  # fmt: skip
    """The Dask task of a point: wait for its directory to be free (a previous attempt
    whose worker died checkpoints on the SIGTERM it got), decide what to run from what
    the directory holds, and run it (:func:`run_point_process`). A point still locked
    after LOCK_WAIT_S is left alone (``running``). ``pile``: the shared pile a point that
    starts from step 0 starts from (its task, :func:`run_pile_task`, ran before this
    one: ``pile_result``); a point whose pile failed fails with its message, one whose
    pile did not get settled (stopped, held elsewhere) is not started."""
    path = Path(run_dir)
    waited = _wait_for_lock(path, key, sweep_id)
    if waited is not None:
        return waited
    if pile is not None and starts_from_zero(path, retry_failed):
        pile_path = Path(pile)
        found = stored(pile_path)
        if found.status == "settled":
            force = stored(path).status in ("failed", "damaged")
            seeded = seeded_command(path, pile_path, force, ranks)
            return run_point_process(seeded, run_dir, key, sweep_id)
        if found.status in ("failed", "damaged"):
            summary = fail_from_pile(path, pile_path)
            return {"key": key, **summary}
        said = (pile_result or {}).get("message") or found.note
        message = f"its pile {PILES_DIR}/{pile_path.name} is {found.status}: {said}"
        return {"key": key, "status": "not_started", "message": message}
    return _run_command(path, point_command(path, retry_failed, ranks), key, sweep_id)


def _run_command(path: Path, command: list[str] | None, key: str, sweep_id: str) -> dict:
    """Run what a directory calls for (None: nothing, it says why); a killed run retried
    from its checkpoint keeps its failure as summary.failed.json."""
    if command is None:
        found = rundir.inspect(path, verify=False)
        return {"key": key, "status": found.status, "message": found.note}
    if "--resume" in command and (path / rundir.SUMMARY).exists():
        try:
            retry_from_checkpoint(path)
        except RunInProgress as exc:
            return {"key": key, "status": "running", "message": str(exc)}
    return run_point_process(command, str(path), key, sweep_id)


def run_pile_task(
    run_dir: str, key: str, sweep_id: str, retry_failed: bool, ranks: int = 1
) -> dict:
    """The Dask task of a shared pile (lammps_heap.sweep.store.PileJob): as a point's
    (:func:`run_point_task`), but its run stops once the pile is settled; a settled pile
    is not run again, a pile a live process holds is left alone."""
    path = Path(run_dir)
    task = f"pile-{key}"
    waited = _wait_for_lock(path, task, sweep_id)
    if waited is not None:
        return waited
    return _run_command(path, pile_command(path, retry_failed, ranks), task, sweep_id)


def _identity(path: Path) -> tuple[int, int, int] | None:
    """Which file is at ``path`` (inode, mtime, size): a rewritten summary is a new one."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def run_point_process(command: list[str], run_dir: str, key: str, sweep_id: str) -> dict:
    """Run one point's command in its own process and return its status.

    The process is in its own process group and dies with the thread that started it
    (SIGTERM, :func:`children.die_with_parent`): a worker killed hard takes its point
    down with it, checkpointed. A finished point is analysed here too (analysis.json,
    profiles.csv). The process's output is appended to RUN_DIR/sweep-run.log. Nothing
    in the directory is removed: a process that ends without writing a new summary.json
    gets one written here (``interrupted`` when it was killed from outside and can go on,
    else ``failed``), unless a live process holds the directory (``running``: refused,
    left alone).
    """
    path = Path(run_dir)
    started = time.monotonic()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with _LOCK:
        if sweep_id in _STOPPING:
            return {"key": key, "status": "not_started", "message": "the sweep was stopped"}
        _ACTIVE.add(key)
        before = _identity(path / rundir.SUMMARY)
        log = open(path / CHILD_LOG, "a")  # noqa: SIM115 - closed below, after the process
        log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} {shlex.join(command)}\n")
        log.flush()
        try:
            proc = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=env, process_group=0, preexec_fn=die_with_parent(signal.SIGTERM),
            )  # fmt: skip
        except OSError:
            log.close()
            _ACTIVE.discard(key)
            raise
        _CHILDREN[key] = proc
    try:
        code = proc.wait()
        log.close()
        with _LOCK:
            _CHILDREN.pop(key, None)
        fresh = _identity(path / rundir.SUMMARY) != before
        summary = rundir.read_json(path / rundir.SUMMARY) if fresh else None
        if summary is None and rundir.is_locked(path):
            summary = {"status": "running", "message": str(RunInProgress(
                str(path), rundir.lock_holder(path))) + ": left alone"}  # fmt: skip
        elif summary is None:
            summary = _crash_summary(path, code)
        if summary["status"] == "interrupted" and -code != signal.SIGKILL:
            # stopped from outside (SIGINT or SIGTERM sent to it): start no more points;
            # one killed outright (the OOM killer) costs that point only
            with _LOCK:
                _STOPPING.add(sweep_id)
        elif summary["status"] in FINISHED_OK:
            try:  # analyse where it ran, in parallel; gather_results reuses analysis.json
                analyse_point(path)
            except Exception as exc:  # gather_results tries again and reports
                logger.warning("analysis of %s failed: %r", path, exc)
    finally:
        log.close()
        with _LOCK:
            _CHILDREN.pop(key, None)
            _ACTIVE.discard(key)
    return {
        "key": key,
        "status": summary["status"],
        "message": summary.get("message", ""),
        "lammps_message": summary.get("lammps_message", ""),
        "returncode": code,
        "wall_time_s": time.monotonic() - started,
    }


def _crash_summary(path: Path, code: int) -> dict[str, Any]:
    """summary.json for a run process that ended without writing one: ``interrupted``
    when it was killed from outside (SIGKILL, SIGTERM, SIGINT, SIGHUP) and can go on
    (from its newest checkpoint, or from step 0 with nothing to lose), else ``failed``."""
    found = rundir.inspect(path, check_lock=False, verify=False)
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        message = f"the run process was killed by {name}"
        if -code in KILLS and found.status in ("interrupted", "pending"):
            where = f"{found.resume.path.name}" if found.resume else "step 0 (no checkpoint yet)"
            summary = {"status": "interrupted", "message": f"{message}; it resumes from {where}",
                       "lammps_message": "", "returncode": code}  # fmt: skip
            rundir.atomic_write_json(path / rundir.SUMMARY, summary)
            return summary
    elif code == 130:
        return {"status": "interrupted", "message": "interrupted before the run started"}
    else:
        message = f"the run process exited with status {code} without a summary"
    tail = (path / CHILD_LOG).read_text(errors="replace").splitlines()[-5:]
    errors = [line for line in tail if "ERROR" in line or "error" in line]
    summary = {
        "status": "failed",
        "message": message + (f": {errors[-1].strip()}" if errors else ""),
        "lammps_message": errors[-1].strip() if errors else "",
        "returncode": code,
    }
    rundir.atomic_write_json(path / rundir.SUMMARY, summary)
    return summary


def running_points() -> list[str]:
    """In a worker: the keys of the points being run or analysed."""
    with _LOCK:
        return sorted(_ACTIVE)


def stop_children(sweep_id: str) -> int:
    """In a worker: start no more points of this sweep; SIGTERM the running ones (the
    engine checkpoints and stops at the next block). Returns how many were signalled."""
    with _LOCK:
        _STOPPING.add(sweep_id)
        procs = list(_CHILDREN.values())
    for proc in procs:
        if proc.poll() is None:
            try:  # the point's whole process group (its own, see run_point_process)
                os.killpg(proc.pid, signal.SIGTERM)
            except OSError:
                proc.send_signal(signal.SIGTERM)
    return len(procs)


@dataclass(frozen=True)
class SweepReport:
    """How a sweep invocation ended: every point's status and what was run."""

    out: Path
    status: dict[str, str]
    ran: int
    interrupted: bool
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for s in self.status.values():
            out[s] = out.get(s, 0) + 1
        return out

    @property
    def exit_code(self) -> int:
        """0 every point finished (done/arrested/not_steady); 1 any failed or damaged;
        130 stopped, or a point left to another process (resumable)."""
        if self.interrupted:
            return 130
        if any(s in ("failed", "damaged") for s in self.status.values()):
            return 1
        if all(s in FINISHED_OK for s in self.status.values()):
            return 0
        return 130  # some point was stopped from outside: resumable


class _Interrupt:
    """SIGTERM -> KeyboardInterrupt in the main thread, so both stop a sweep cleanly."""

    def __enter__(self) -> _Interrupt:
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)


def check_scheduler_address(address: str) -> None:
    """A Dask scheduler address: SCHEME://HOST:PORT with a network scheme (tcp, tls, ...)."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import backends

    rule = "is not a Dask scheduler address: give tcp://HOST:PORT (e.g. tcp://node001:8786)"
    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        raise ConfigError("{scheduler|--scheduler}", address, rule) from None
    if scheme not in backends or scheme == "inproc" or not host or any(c.isspace() for c in host):
        raise ConfigError("{scheduler|--scheduler}", address, rule)
    if not 0 < int(port) < 65536:
        raise ConfigError("{scheduler|--scheduler}", address, "its port must lie in [1, 65535]")


@contextmanager
def _caller_script_hidden() -> Iterator[None]:
    """While a LocalCluster's worker processes start (and may restart), hide the calling
    script from multiprocessing: its spawned processes import the parent's ``__main__``
    file again, which would run a script that calls run_sweep (a notebook, the command
    line, or a script under ``if __name__ == "__main__"`` are not affected) once more in
    every worker."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or getattr(main, "__spec__", None) is not None or path is None:
        yield
        return
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


def _start_client(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    """A Dask client: to ``scheduler`` when given, else to a LocalCluster of ``workers``
    single-threaded worker processes (whose SIGINT is ignored: Ctrl-C is handled here)."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a declared dependency
        raise LammpsHeapError(
            "sweeps need dask.distributed: pip install 'dask[distributed]'"
        ) from None
    if scheduler:
        check_scheduler_address(scheduler)
        try:
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(
                "{scheduler|--scheduler}", scheduler, f"cannot reach it ({exc})"
            ) from None
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    # Workers spawned now inherit SIG_IGN: a Ctrl-C does not kill them mid-task.
    try:
        with dask.config.set(QUIET_DASK):
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                silence_logs=logging.ERROR,
                # no dashboard; the scheduler's HTTP server (always there) on a free
                # local port, so that two sweeps do not both ask for 8787
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            )  # fmt: skip
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


class _Progress:
    """An overall bar (when :func:`~lammps_heap.engine.reporters.progress_wanted`) or a
    log line per point."""

    def __init__(self, total: int, verbose: bool | None) -> None:
        self.total, self.finished = total, 0
        self.bar = None
        if progress_wanted(verbose):
            self.bar = progress_bar(total=total, desc="sweep", unit="point", file=sys.stderr,
                                    dynamic_ncols=True)  # fmt: skip

    def update(self, running: int, failed: int, job: Job | None = None, result=None) -> None:
        if job is not None:
            self.finished += 1
        if self.bar is not None:
            if job is not None:
                self.bar.update(1)
            self.bar.set_postfix_str(f"running={running} failed={failed}")
        elif job is not None:
            message = spell(result.get("message", ""), cli=True)
            logger.info(
                f"[{self.finished}/{self.total}] {job.point.key} "
                f"({job.point.label}): {result['status']} {message}".rstrip()
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def point_ranks(jobs: list[Job], workers: int, scheduler: str | None) -> int:
    """The MPI ranks of every point process of a local sweep: the cores its workers leave
    over (workers // points), as far as a lone run would take them
    (:func:`lammps_heap._mpi.auto_ranks`, by the smallest pile), else 1. On a 2-core
    machine a sweep with one point to run gives it both cores. Points started on a
    scheduler's workers get one rank (their cores are the cluster's business)."""
    if scheduler is not None or not jobs:
        return 1
    spare = min(workers, free_cores()) // len(jobs)
    return min(auto_ranks(job.point.config.grains.count, spare) for job in jobs)


def execute_jobs(
    sweep: Sweep,
    out: Path,
    jobs: list[Job],
    status: dict[str, str],
    *,
    workers: int,
    scheduler: str | None = None,
    verbose: bool | None = None,
    notes: dict[str, str] | None = None,
    ranks: int = 1,
    piles: list[PileJob] | None = None,
) -> tuple[dict[str, str], dict[str, str], bool]:
    """Run the jobs as Dask tasks; keep index.json current. Returns (status, messages,
    interrupted?). Ctrl-C (or SIGTERM) asks every running point to checkpoint and stop,
    waits for them, and closes the cluster; every point stays resumable. ``piles``: the
    shared piles, each a task of its own that the tasks of its points wait for."""
    status, notes = dict(status), dict(notes or {})
    sweep_id = uuid.uuid4().hex
    hidden = _caller_script_hidden()
    hidden.__enter__()
    try:
        client, cluster = _start_client(min(workers, len(jobs)), scheduler)
    except BaseException:
        hidden.__exit__(None, None, None)
        raise
    progress = _Progress(len(jobs), verbose)
    futures: dict[Any, Job] = {}
    pile_futures: dict[Path, Any] = {}
    lost: set[str] = set()  # points whose task died with its workers: the directory says
    interrupted = False
    try:
        for pile in piles or []:
            pile_futures[pile.run_dir] = client.submit(
                run_pile_task, str(pile.run_dir), pile.key, sweep_id, pile.retry_failed, ranks,
                key=f"lammps-heap-pile-{pile.key}-{sweep_id[:8]}", pure=False, retries=0,
            )  # fmt: skip
        for job in jobs:
            status[job.point.key] = "queued"
            shared = {}
            if job.pile is not None and job.pile in pile_futures:
                shared = {"pile": str(job.pile), "pile_result": pile_futures[job.pile]}
            future = client.submit(
                run_point_task, str(job.run_dir), job.point.key, sweep_id, job.retry_failed,
                ranks, key=f"lammps-heap-{job.point.key}-{sweep_id[:8]}", pure=False,
                retries=0, **shared,
            )  # fmt: skip
            futures[future] = job
        write_index(sweep, out, status, notes)
        pending = set(futures)
        running_keys: set[str] = set()
        last_poll = 0.0
        while pending:
            time.sleep(POLL_S)
            changed = False
            for future in [f for f in pending if f.done()]:
                pending.discard(future)
                job = futures[future]
                result = _result(future, job)
                if result.get("task_failed"):
                    lost.add(job.point.key)
                status[job.point.key] = result["status"]
                notes[job.point.key] = result.get("lammps_message") or result.get("message", "")
                failed = sum(status[j.point.key] == "failed" for j in jobs)
                progress.update(len(running_keys), failed, job, result)
                changed = True
            if time.monotonic() - last_poll > STATUS_POLL_S:
                last_poll = time.monotonic()
                running_keys = _running(client, futures, pending)
                for future in pending:
                    key = futures[future].point.key
                    new = "running" if key in running_keys else "queued"
                    changed |= status[key] != new
                    status[key] = new
                failed = sum(status[j.point.key] == "failed" for j in jobs)
                progress.update(len(running_keys), failed)
            if changed:
                write_index(sweep, out, status, notes)
    except KeyboardInterrupt:
        interrupted = True
        progress.close()
        logger.warning("stopping: running points checkpoint and stop "
                       "(Ctrl-C again to leave at once)")  # fmt: skip
        _stop(client, sweep_id, [*futures, *pile_futures.values()])
    finally:
        progress.close()
        _close(client, cluster)
        hidden.__exit__(None, None, None)
    for job in jobs:  # the run directories are the truth once the tasks are over
        key = job.point.key
        if status[key] in ("queued", "running", "not_started") or interrupted or key in lost:
            found = stored(job.run_dir)
            status[key] = found.status
            if found.note and found.status in ("running", "damaged"):
                notes[key] = found.note
    write_index(sweep, out, status, notes)
    return status, notes, interrupted


def _result(future: Any, job: Job) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as exc:  # the task itself failed (a worker died): the point did not
        return {"key": job.point.key, "status": "failed", "message": f"task failed: {exc}",
                "task_failed": True}  # fmt: skip


def _running(client: Any, futures: dict[Any, Job], pending: set) -> set[str]:
    """The points being run (or analysed) on some worker right now."""
    try:
        per_worker = client.run(running_points)
    except Exception:  # a worker is busy starting or gone: report nothing this time
        return set()
    live = {key for keys in per_worker.values() for key in keys}
    return {futures[f].point.key for f in pending if futures[f].point.key in live}


def _stop(client: Any, sweep_id: str, futures: list) -> None:
    """Tell every worker to stop this sweep; wait for the running points to stop."""
    from dask.distributed import wait

    try:
        client.run(stop_children, sweep_id)
        wait(futures, timeout=STOP_GRACE_S)
    except KeyboardInterrupt:
        logger.warning("leaving now; the running points were told to stop")
    except Exception as exc:  # a timeout, or workers already gone
        logger.warning("while stopping: %r", exc)


def _close(client: Any, cluster: Any) -> None:
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    except Exception:  # pragma: no cover - best effort at shutdown
        pass


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    verbose: bool | None = None,
    quiet: bool | None = None,
    results: bool = True,
    figures: bool = True,
    ranks: int | None = None,
    share_settle: bool | None = None,
) -> SweepReport:
    """Run every point of ``sweep`` not finished yet into ``out`` (each on ``ranks`` MPI
    ranks; None: :func:`point_ranks`, one unless the points to run are fewer than the
    local workers); then analyse every finished point, gather the results and draw the
    figures.

    ``workers`` local worker processes (default: every core), or ``scheduler``, the
    address of a running Dask scheduler; ``retry_failed`` reruns failed and damaged points;
    ``verbose``: a progress bar (None: on a terminal or in a notebook; ``quiet=True`` is
    ``verbose=False``). What happens is logged (``logging``, INFO: a line per point).
    ``share_settle``: the points still to start that make the same pile settle it once
    (SWEEP_DIR/piles/<key>) and start from it (None: the sweep file's ``share_settle``,
    true by default; False: every point settles its own).
    """
    if quiet:
        verbose = False
    out = Path(out).resolve()  # the run processes get absolute run directories
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise ConfigError("{workers|--workers}", workers, "must be >= 1")
    if ranks is not None and ranks < 1:
        raise ConfigError("{ranks|--ranks}", ranks, "must be >= 1")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if out.exists() and not out.is_dir():
        raise ConfigError("{out|--out}", str(out), "exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("{out|--out}", str(out), f"cannot be made: {exc.strerror}") from None
    adopted = adopt_older_points(sweep, out)
    if adopted:
        logger.info(f"sweep: {len(adopted)} point directories of an older version renamed to "
                    "their hash (same configuration)")  # fmt: skip
    prepare_store(sweep, out)
    notes: dict[str, str] = {}
    jobs, status = plan_jobs(sweep, out, retry_failed, notes)
    piles: list[PileJob] = []
    if sweep.share_settle if share_settle is None else share_settle:
        jobs, piles = plan_piles(out, jobs, retry_failed, notes)
        for pile in piles:
            logger.info(f"sweep: pile {pile.name} settled once for {len(pile.points)} points")
    write_index(sweep, out, status, notes)
    interrupted = False
    if jobs:
        skipped = len(sweep.points) - len(jobs)
        logger.info(f"sweep {sweep.source}: {len(sweep.points)} points, {len(jobs)} to run, "
                    f"{skipped} finished already; into {out}")  # fmt: skip
        if ranks is None:
            ranks = point_ranks(jobs, workers, scheduler)
            if ranks > 1:
                logger.info(f"sweep: {len(jobs)} points to run on {workers} workers: "
                            f"{ranks} MPI ranks each")  # fmt: skip
        with _Interrupt():
            status, notes, interrupted = execute_jobs(
                sweep, out, jobs, status, workers=workers, scheduler=scheduler,
                verbose=verbose, notes=notes, ranks=ranks, piles=piles,
            )  # fmt: skip
    messages: list[str] = []
    if not interrupted and results:
        tables = gather_results(sweep, out)
        if figures:
            _, notes_ = plot_sweep(tables)
            messages += notes_
    return SweepReport(out, status, len(jobs), interrupted, tuple(messages))
