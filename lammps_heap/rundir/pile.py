"""A shared pile: one run directory settles a pile that several points start from.

Points whose decks agree before the tilt (:func:`lammps_heap.deck.pile_key`) make the same
pile. A sweep settles it once in a pile directory: a run directory with ``pile.json``
(:func:`mark_pile`), whose run stops after the stage that file names with a checkpoint
(status ``settled``). Each point then starts from a copy of that checkpoint
(:func:`seed_from_pile`): the restart file and its record (the same bytes, so the same
record), monitor.csv's lines, LAMMPS's log and run.log's lines up to it, and
``from_pile.json`` (which pile, and its stages' timings for the point's summary). The
point resumes from it as from a checkpoint of its own.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path
from typing import Any

from lammps_heap.config import SimulationConfig, load_config
from lammps_heap.deck import PILE_STAGES, config_pile_key, pile_key
from lammps_heap.errors import ConfigError, RunDirError
from lammps_heap.rundir.checkpoints import (
    Checkpoint,
    checkpoint_path,
    read_checkpoints,
    record_path,
)
from lammps_heap.rundir.files import (
    CONFIG,
    DECK,
    FROM_PILE,
    LAMMPS_LOG,
    MONITOR,
    PILE,
    RUN_LOG,
    STATE,
    SUMMARY,
    append_run_log,
    atomic_write_json,
    atomic_write_text,
    monitor_text,
    read_json,
    read_monitor,
)
from lammps_heap.rundir.lifecycle import prepare_run_dir
from lammps_heap.rundir.state import inspect

PILE_STOP = PILE_STAGES[-1]  # a pile's run stops after this stage: the bed is glued


def mark_pile(pile_dir: Path, key: str, name: str, points: list[str]) -> None:
    """Write (or update) ``pile.json``: this run directory settles pile ``key`` (called
    ``name`` in what the points say, e.g. ``piles/<key>``) for ``points``; its run stops
    after :data:`PILE_STOP`. Points named before are kept."""
    pile_dir = Path(pile_dir)
    old = read_json(pile_dir / PILE) or {}
    known = [p for p in old.get("points", []) if isinstance(p, str)]
    doc = {"key": key, "name": name, "stop_after": PILE_STOP,
           "points": known + [p for p in points if p not in known]}  # fmt: skip
    if old != doc:
        atomic_write_json(pile_dir / PILE, doc)


def pile_stop_after(run_dir: Path) -> str | None:
    """The stage after which the run in ``run_dir`` stops: its pile.json's, None for a
    point."""
    doc = read_json(Path(run_dir) / PILE)
    stage = doc.get("stop_after") if doc else None
    return stage if stage in PILE_STAGES else None


def has_pile(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` has built its pile: its newest good checkpoint lies
    at the end of :data:`PILE_STOP` or after it."""
    checkpoint = inspect(run_dir, check_lock=False, verify=False).resume
    if checkpoint is None:
        return False
    progress = checkpoint.progress
    return progress.stage not in PILE_STAGES or (
        progress.stage == PILE_STOP and progress.stage_done
    )


def pile_origin(run_dir: Path) -> dict[str, Any] | None:
    """A point's from_pile.json: the pile it started from (None: it settled its own)."""
    return read_json(Path(run_dir) / FROM_PILE)


def pile_checkpoint(pile_dir: Path) -> Checkpoint:
    """The checkpoint a settled pile ends with (its sha256 checked against its record);
    RunDirError when the pile is not settled or its checkpoint is not good."""
    pile_dir = Path(pile_dir)
    summary = read_json(pile_dir / SUMMARY) or {}
    if summary.get("status") != "settled":
        found = inspect(pile_dir, check_lock=False, verify=False)
        raise RunDirError(str(pile_dir), f"is not a settled pile (status {found.status})")
    step = (summary.get("steps") or {}).get("final")
    checkpoints, _ = read_checkpoints(pile_dir, verify=True)
    for cp in checkpoints:
        if cp.step == step and not cp.problem and cp.progress.stage == PILE_STOP:
            return cp
    problems = "; ".join(f"{c.path.name} {c.problem}" for c in checkpoints if c.problem)
    raise RunDirError(str(pile_dir), f"holds no good checkpoint at step {step} after stage "
                      f"{PILE_STOP}" + (f" ({problems})" if problems else ""))  # fmt: skip


def _sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def seed_from_pile(
    config: SimulationConfig, run_dir: Path, pile_dir: Path, *, force: bool = False
) -> Checkpoint:
    """Make ``run_dir`` a run of ``config`` that goes on from the settled pile in
    ``pile_dir``: a fresh run directory (as :func:`prepare_run_dir`: refused where a run
    has anything to lose, unless ``force``) holding the pile's checkpoint, its record,
    the pile's monitor.csv lines, log.lammps and run.log up to it, and from_pile.json;
    the point then resumes from it. The pile's deck must make this configuration's pile
    (the same :func:`~lammps_heap.deck.pile_key`), else RunDirError. Written in an order
    that a kill at any point leaves either a directory that starts over (no checkpoint
    yet) or one that resumes from the copy (its record is written before it)."""
    run_dir, pile_dir = Path(run_dir), Path(pile_dir)
    found = inspect(run_dir, check_lock=False, verify=False)
    empty = found.status == "pending" or (found.status == "interrupted" and found.resume is None)
    if not (empty or force):
        raise ConfigError("{run_dir|--out}", str(run_dir), f"holds a run with status "
                          f"{found.status}; start over with {{force=True|--force}}")  # fmt: skip
    checkpoint = pile_checkpoint(pile_dir)
    try:
        theirs = pile_key((pile_dir / DECK).read_text(), load_config(pile_dir / CONFIG)
                          .steady.settled_energy)  # fmt: skip
    except OSError as exc:
        raise RunDirError(str(pile_dir), f"cannot read its deck: {exc.strerror}") from None
    ours = config_pile_key(config)
    if theirs != ours:
        raise RunDirError(str(pile_dir), f"makes pile {theirs}, not this point's pile {ours} "
                          "(their decks differ before the tilt)")  # fmt: skip
    marker = read_json(pile_dir / PILE) or {}
    name = str(marker.get("name") or pile_dir.name)
    summary = read_json(pile_dir / SUMMARY) or {}
    prepare_run_dir(config, run_dir, force=True, keep_log=found.status != "pending")
    step, record = checkpoint.step, checkpoint.record
    assert record is not None  # a good checkpoint has its record
    if (pile_dir / LAMMPS_LOG).exists():
        shutil.copyfile(pile_dir / LAMMPS_LOG, run_dir / (LAMMPS_LOG + ".tmp"))
        os.replace(run_dir / (LAMMPS_LOG + ".tmp"), run_dir / LAMMPS_LOG)
    rows, _ = read_monitor(pile_dir / MONITOR, step)
    atomic_write_text(run_dir / MONITOR, monitor_text(rows))
    try:  # the pile's events but its own status line, which is not the point's
        pile_log = (pile_dir / RUN_LOG).read_text(errors="replace").splitlines(keepends=True)
    except OSError:
        pile_log = []
    with open(run_dir / RUN_LOG, "a") as handle:
        handle.writelines(line for line in pile_log if " status settled: " not in line)
    origin = {
        "pile": name, "key": ours, "path": os.path.relpath(pile_dir, run_dir), "step": step,
        "stage": record.get("stage"),
        "timings": (summary.get("timings") or {}).get("stages") or {},
        "wall_time_s": (summary.get("timings") or {}).get("wall_time_s"),
    }  # fmt: skip
    atomic_write_json(run_dir / FROM_PILE, origin)
    target = checkpoint_path(run_dir, step)
    partial = target.with_name(target.name + ".tmp")
    shutil.copyfile(checkpoint.path, partial)
    if _sha256(partial) != record.get("sha256"):
        partial.unlink()
        raise RunDirError(str(pile_dir), f"{checkpoint.path.name} changed while it was copied")
    atomic_write_json(record_path(run_dir, step), record)
    os.replace(partial, target)
    atomic_write_json(run_dir / STATE, record)
    append_run_log(run_dir, f"settled in {name}: goes on from its {checkpoint.path.name} "
                   f"(step {step}, after stage {record.get('stage')})")  # fmt: skip
    return checkpoint
