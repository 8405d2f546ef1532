"""A sweep's store (after signac): one run directory per point, named by its hash.

SWEEP_DIR/points/<hash>/ is the run directory of one point (lammps_heap.rundir) with
point.json (its axis values, replica, seed and group) beside it; SWEEP_DIR/index.json lists
every point with its status. What a point's directory holds decides what runs next
(:func:`plan_jobs`, and again in the task itself, :func:`point_command`).

SWEEP_DIR/piles/<key>/ is a shared pile (lammps_heap.rundir.pile): the points still to
start whose decks agree before the tilt (lammps_heap.deck.pile_key) settle it once there
and start from its checkpoint (:func:`plan_piles`). A pile directory is not a point: the
index and the results do not list it.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lammps_heap import rundir
from lammps_heap.config import SimulationConfig, older_readings, to_toml
from lammps_heap.errors import ConfigError, LammpsHeapError, RunInProgress, spell
from lammps_heap.sweep.grid import Sweep, SweepPoint

logger = logging.getLogger(__name__)

POINTS_DIR = "points"
PILES_DIR = "piles"
INDEX = "index.json"
POINT_JSON = "point.json"
CHILD_LOG = "sweep-run.log"  # the run process's stdout and stderr, appended per attempt
FINISHED_OK = ("done", "arrested", "not_steady")


def point_dir(out: Path, point: SweepPoint) -> Path:
    return Path(out) / POINTS_DIR / point.key


def _config_key(config: SimulationConfig) -> str:
    return json.dumps(config.to_dict(), sort_keys=True)


def adopt_older_points(sweep: Sweep, out: Path) -> dict[str, str]:
    """Give back their points to directories named by an older version's hash.

    A point's directory is named by the hash of its whole resolved configuration, so a
    setting added to the package renames every point. A directory of the store whose
    config.toml, read by this version, is exactly a point's configuration is that point:
    it is renamed to the point's hash (unless a live process holds it). The settings it
    lacks are read at their defaults, and those that turn a new behaviour on (the
    precision stop, the settle check, the drift rule) also at the value that leaves it
    off, as the version that wrote it ran it, in every combination
    (:func:`~lammps_heap.config.older_readings`), so that a sweep file that asks for the
    older behaviour finds its older points. A configuration that differs in any other
    value (a changed default included) is not adopted: that point runs anew. Returns {old
    name: new name}.
    """
    points = Path(out) / POINTS_DIR
    if not points.is_dir():
        return {}
    keys = {p.key for p in sweep.points}
    wanted = {_config_key(p.config): p.key for p in sweep.points if not (points / p.key).exists()}
    if not wanted:
        return {}
    moved = {}
    for path in sorted(points.iterdir()):
        if path.name in keys or not (path / rundir.CONFIG).exists():
            continue
        try:
            readings = older_readings(path / rundir.CONFIG)
        except LammpsHeapError:
            continue
        key = next((wanted[k] for k in map(_config_key, readings) if k in wanted), None)
        if key is None or (points / key).exists() or rundir.is_locked(path):
            continue
        path.rename(points / key)
        moved[path.name] = key
        logger.info("point %s adopted as %s (same configuration, older hash)", path.name, key)
    return moved


def stored(run_dir: Path) -> rundir.Found:
    """What a point's run directory holds (:func:`rundir.inspect`; checkpoints checked by
    size: the run process checks their sha256 when it resumes)."""
    return rundir.inspect(run_dir, verify=False)


def stored_status(run_dir: Path) -> str:
    """A point's status from its run directory: ``running`` (locked by a live process),
    a finished status from summary.json, ``interrupted`` (stopped or killed after it
    started: resumable), ``damaged`` (cannot go on without starting over) or ``pending``."""
    return stored(run_dir).status


def prepare_store(sweep: Sweep, out: Path) -> None:
    """Make every point's directory: point.json (axis values) and, for a point not run
    yet, its configuration (config.toml, which the engine rewrites with versions). A
    point that a live process is running is left alone."""
    for point in sweep.points:
        path = point_dir(out, point)
        path.mkdir(parents=True, exist_ok=True)
        if rundir.is_locked(path):
            continue
        doc = {
            "hash": point.key,
            "group": point.group,
            "values": point.values_dict,
            "replica": point.replica,
            "seed": point.config.protocol.seed,
            "sweep": sweep.source,
        }
        if rundir.read_json(path / POINT_JSON) != doc:
            rundir.atomic_write_json(path / POINT_JSON, doc)
        if not (path / rundir.CONFIG).exists():
            rundir.atomic_write_text(path / rundir.CONFIG, to_toml(point.config))


def write_index(sweep: Sweep, out: Path, status: dict[str, str], notes: dict[str, str]) -> None:
    """SWEEP_DIR/index.json: every point with its hash, axis values and status."""
    counts: dict[str, int] = {}
    for point in sweep.points:
        counts[status[point.key]] = counts.get(status[point.key], 0) + 1
    doc = {
        "sweep": sweep.source,
        "axes": list(sweep.axes),
        "replicas": sweep.replicas,
        "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "counts": counts,
        "points": [
            {
                "hash": p.key,
                "group": p.group,
                "index": p.index,
                "values": p.values_dict,
                "replica": p.replica,
                "status": status[p.key],
                "message": spell(notes.get(p.key, ""), cli=True),
                "dir": f"{POINTS_DIR}/{p.key}",
            }
            for p in sweep.points
        ],
    }
    rundir.atomic_write_json(Path(out) / INDEX, doc)


def read_index(out: Path) -> dict[str, Any]:
    """SWEEP_DIR/index.json; ConfigError when it is missing or damaged."""
    path = Path(out) / INDEX
    doc = rundir.read_json(path)
    if doc is None and path.exists():
        raise ConfigError("{out|SWEEP_DIR}", str(out), "its index.json is damaged (run the "
                          "sweep again to rewrite it)")  # fmt: skip
    if doc is None or not isinstance(doc.get("axes", []), list):
        raise ConfigError(
            "{out|SWEEP_DIR}", str(out), "holds no index.json (not a sweep directory)"
        )
    return doc


@dataclass(frozen=True)
class Job:
    """A point to run: ``resume`` continues its checkpoint, else a fresh run (as planned;
    the task decides again when it starts, from what the directory holds then)."""

    point: SweepPoint
    run_dir: Path
    resume: bool
    retry_failed: bool = False
    pile: Path | None = None  # the shared pile it starts from (a fresh start only)

    def command(self) -> list[str]:
        return _command(self.run_dir, resume=self.resume, force=self.retry_failed)


def _command(run_dir: Path, resume: bool, force: bool, ranks: int = 1) -> list[str]:
    if resume:
        argv = ["run", "--resume", str(run_dir)]
    else:
        argv = ["run", str(run_dir / rundir.CONFIG), "--out", str(run_dir)]
        argv += ["--force"] if force else []
    argv += ["--ranks", str(ranks)]  # always: a lone run's default follows the machine
    return [sys.executable, "-m", "lammps_heap", *argv, "--quiet", "--no-figures"]


def _killed_with_checkpoint(run_dir: Path) -> bool:
    """A failed point that was killed or crashed (no LAMMPS error) and holds a checkpoint
    it can resume from: a retry resumes it rather than start it over."""
    summary = rundir.read_json(run_dir / rundir.SUMMARY) or {}
    if summary.get("status") != "failed" or summary.get("lammps_message"):
        return False
    if rundir.finished_evidence(run_dir):  # the engine itself ended it: not a kill
        return False
    checkpoints, _ = rundir.read_checkpoints(run_dir, verify=False)
    return any(not cp.problem for cp in checkpoints)


def plan_jobs(
    sweep: Sweep, out: Path, retry_failed: bool, notes: dict[str, str] | None = None
) -> tuple[list[Job], dict[str, str]]:
    """Which points to run: finished ones (done/arrested/not_steady) are skipped,
    interrupted ones resumed, pending ones started; failed and damaged ones only with
    ``retry_failed``: from their checkpoint when the process was killed, else from
    scratch. A point a live process holds (``running``) is left alone. Returns the jobs
    and every point's stored status; ``notes`` gets what was found where it matters."""
    jobs, status = [], {}
    for point in sweep.points:
        path = point_dir(out, point)
        found = stored(path)
        status[point.key] = found.status
        if notes is not None and found.status in ("running", "damaged"):
            notes[point.key] = found.note
        if found.status in FINISHED_OK or found.status == "running":
            continue
        if found.status in ("failed", "damaged") and not retry_failed:
            continue
        resume = found.status == "interrupted" or _killed_with_checkpoint(path)
        jobs.append(Job(point, path, resume=resume, retry_failed=retry_failed))
    return jobs, status


def point_command(run_dir: Path, retry_failed: bool, ranks: int = 1) -> list[str] | None:
    """The run command for a point, decided from what its directory holds now (in the
    task, so that a task rescheduled after its worker died resumes what the first attempt
    checkpointed): None when there is nothing to run."""
    found = rundir.inspect(run_dir, check_lock=False, verify=False)
    if found.status in FINISHED_OK or found.status == "running":
        return None
    if found.status in ("failed", "damaged"):
        if not retry_failed:
            return None
        if _killed_with_checkpoint(run_dir):
            return _command(run_dir, resume=True, force=False, ranks=ranks)
        return _command(run_dir, resume=False, force=True, ranks=ranks)
    return _command(run_dir, resume=found.status == "interrupted", force=False, ranks=ranks)


def starts_from_zero(run_dir: Path, retry_failed: bool) -> bool:
    """Whether a point's next run starts at step 0 (nothing of its own to go on from):
    pending, stopped before its first checkpoint, or failed or damaged and rerun from
    scratch by ``retry_failed``. Such a point can start from a shared pile instead."""
    found = rundir.inspect(run_dir, check_lock=False, verify=False)
    if found.status == "pending":
        return True
    if found.status == "interrupted":
        return found.resume is None
    if found.status in ("failed", "damaged"):
        return retry_failed and not _killed_with_checkpoint(run_dir)
    return False


@dataclass(frozen=True)
class PileJob:
    """A shared pile to settle: its key, its run directory (SWEEP_DIR/piles/<key>), the
    configuration it is run with (its first point's: every point of the pile renders the
    same deck before the tilt) and the points that start from it."""

    key: str
    run_dir: Path
    config: SimulationConfig
    points: tuple[str, ...]
    retry_failed: bool = False

    @property
    def name(self) -> str:
        return f"{PILES_DIR}/{self.key}"


def pile_dir(out: Path, key: str) -> Path:
    return Path(out) / PILES_DIR / key


def plan_piles(
    out: Path, jobs: list[Job], retry_failed: bool, notes: dict[str, str] | None = None
) -> tuple[list[Job], list[PileJob]]:
    """Share the settle: the jobs that start from step 0 (:func:`starts_from_zero`) are
    grouped by pile key (lammps_heap.deck.config_pile_key); a group of two or more, or
    one whose pile directory exists already, gets a :class:`PileJob` and its jobs start
    from that pile. A pile that a live process holds is left alone, and so are its
    points (not run: ``notes`` says why). Returns the jobs (those of a held pile left
    out) and the piles to run; each pile's directory gets pile.json and its
    configuration."""
    from lammps_heap.deck import config_pile_key

    groups: dict[str, list[Job]] = {}
    for job in jobs:
        if starts_from_zero(job.run_dir, retry_failed):  # (also one stopped while seeded)
            groups.setdefault(config_pile_key(job.point.config), []).append(job)
    sharing: dict[str, Path] = {}
    held: set[str] = set()
    piles = []
    for key, members in groups.items():
        path = pile_dir(out, key)
        if len(members) < 2 and not path.exists():
            continue
        names = [j.point.key for j in members]
        if rundir.is_locked(path):
            note = str(RunInProgress(f"its pile {PILES_DIR}/{key}", rundir.lock_holder(path)))
            for name in names:
                held.add(name)
                if notes is not None:
                    notes[name] = note + ": left alone"
            continue
        path.mkdir(parents=True, exist_ok=True)
        rundir.mark_pile(path, key, f"{PILES_DIR}/{key}", names)
        if not (path / rundir.CONFIG).exists():
            rundir.atomic_write_text(path / rundir.CONFIG, to_toml(members[0].point.config))
        piles.append(PileJob(key, path, members[0].point.config, tuple(names), retry_failed))
        sharing.update({name: path for name in names})
    planned = [
        replace(job, pile=sharing.get(job.point.key)) for job in jobs if job.point.key not in held
    ]
    return planned, piles


def pile_command(run_dir: Path, retry_failed: bool, ranks: int = 1) -> list[str] | None:
    """The run command of a pile (as :func:`point_command`): None once it is settled."""
    if rundir.inspect(run_dir, check_lock=False, verify=False).status == "settled":
        return None
    return point_command(run_dir, retry_failed, ranks)


def seeded_command(run_dir: Path, pile: Path, force: bool, ranks: int = 1) -> list[str]:
    """The run command of a point that starts from the settled pile ``pile``."""
    command = _command(run_dir, resume=False, force=force, ranks=ranks)
    return [*command, "--pile", str(pile)]


def fail_from_pile(run_dir: Path, pile: Path) -> dict[str, Any]:
    """A point whose pile failed fails with the pile's message (its summary.json says so;
    ``--retry-failed`` reruns the pile, then the point). Returns the summary; a point a
    live process holds is left alone (``running``)."""
    found = rundir.inspect(pile, verify=False)
    summary = rundir.read_json(pile / rundir.SUMMARY) or {}
    marker = rundir.read_json(pile / rundir.PILE) or {}
    name = str(marker.get("name") or pile.name)
    doc = {
        "status": "failed",
        "message": f"its pile {name} {found.status}: {found.note or summary.get('message', '')}",
        "lammps_message": summary.get("lammps_message", ""),
        "settled_in": name,
    }
    try:
        with rundir.locked(run_dir, create=False):
            rundir.atomic_write_json(run_dir / rundir.SUMMARY, doc)
            rundir.append_run_log(run_dir, f"status failed: {doc['message']}")
    except RunInProgress as exc:
        return {"status": "running", "message": str(exc)}
    return doc


def retry_from_checkpoint(run_dir: Path) -> None:
    """A killed point retried from its checkpoint: its failure summary is kept as
    summary.failed.json (``run --resume`` refuses a directory whose summary is final)."""
    with rundir.locked(run_dir, create=False):
        if _killed_with_checkpoint(run_dir):
            os.replace(run_dir / rundir.SUMMARY, run_dir / "summary.failed.json")
