"""Checkpoints and their records, and the step-blocked output files a resume cuts back.

LAMMPS's own output files (series.dat, profiles.dat, grains.dump, contacts.dump) are made
of blocks, one per output step (lammps_heap.outputs.split_blocks); when a run resumes from
a checkpoint at step S, the blocks after S are dropped from the old files and the new
blocks appended, so the result is what a straight run would have written.

Each checkpoint has a record beside it (checkpoint.STEP.json: where the run was, and the
checkpoint's size and sha256), so a resume can tell a damaged checkpoint from a good one
and needs no state.json.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypeGuard

from lammps_heap.deck import STAGES
from lammps_heap.errors import RunDirError
from lammps_heap.outputs import split_blocks
from lammps_heap.rundir.files import (
    CHECKPOINT_PREFIX,
    CONTACTS,
    PROFILES,
    SERIES,
    SNAPSHOTS,
    STATE,
    atomic_write_json,
    atomic_write_text,
    checkpoint_name,
    checkpoint_record_name,
    read_json,
)

BLOCK_FILES = {
    SERIES: "ave_time",
    PROFILES: "ave_chunk",
    SNAPSHOTS: "dump",
    CONTACTS: "dump",  # dump local: the same frame layout (ITEM: NUMBER OF ENTRIES)
}
OLD_SUFFIX = ".before-resume"
CHECKPOINTS_KEPT = 2  # the newest two: a resume falls back on the older if the newer is damaged


def _join(old: Path, current: Path, kind: str, up_to: int | None) -> list[str]:
    """Header and blocks of ``old`` followed by the later blocks of ``current``, keeping
    only steps <= ``up_to`` (all when None)."""
    old_header, old_blocks = split_blocks(old.read_text(), kind) if old.exists() else ([], [])
    header, blocks = split_blocks(current.read_text(), kind) if current.exists() else ([], [])
    last_old = old_blocks[-1][0] if old_blocks else None
    joined = old_blocks + [b for b in blocks if last_old is None or b[0] > last_old]
    if up_to is not None:
        joined = [b for b in joined if b[0] <= up_to]
    return (old_header or header) + [line for _, block in joined for line in block]


def set_aside_for_resume(run_dir: Path, step: int) -> None:
    """Before resuming at ``step``: keep the blocks up to ``step`` of each output file (and
    of any part set aside by an earlier resume) in ``NAME.before-resume``."""
    for name, kind in BLOCK_FILES.items():
        current, old = run_dir / name, run_dir / (name + OLD_SUFFIX)
        lines = _join(old, current, kind, up_to=step)
        if lines:
            atomic_write_text(old, "".join(lines))
        current.unlink(missing_ok=True)


def merge_after_resume(run_dir: Path) -> None:
    """Join each ``NAME.before-resume`` with the blocks written since into ``NAME``."""
    for name, kind in BLOCK_FILES.items():
        current, old = run_dir / name, run_dir / (name + OLD_SUFFIX)
        if old.exists():
            atomic_write_text(current, "".join(_join(old, current, kind, up_to=None)))
            old.unlink()


def iter_checkpoints(run_dir: Path) -> Iterator[tuple[int, Path]]:
    """(step, path) of the checkpoint restart files, newest first."""
    found = []
    for path in run_dir.glob(checkpoint_name("*")):
        try:
            found.append((int(path.name.removeprefix(CHECKPOINT_PREFIX).split(".")[0]), path))
        except (IndexError, ValueError):
            continue
    yield from sorted(found, reverse=True)


DAMAGED_SUFFIX = ".damaged"


@dataclass
class Progress:
    """Where a run is; saved with every checkpoint (its record and state.json)."""

    stage: str = "build"
    stage_done: bool = False
    stage_start: int = 0
    step: int = 0
    tilt_step: int | None = None
    window_start: int | None = None
    window_end: int | None = None  # set when the averaging stopped at its target precision
    steady: dict[str, Any] | None = None
    outcome: str | None = None  # arrested / not_steady, decided in the flow stage
    bed: dict[str, Any] | None = None
    # the current stage's wall and cpu seconds and steps up to this checkpoint, over every
    # process that ran it: a stage resumed midway keeps its earlier processes' cost
    stage_clock: dict[str, float] | None = None
    stage_timings: dict[str, Any] | None = None  # of the stages finished by this checkpoint

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> Progress:
        """The progress saved in a checkpoint record; RunDirError when it is not one."""
        types: dict[str, type | tuple[type, ...]] = {
            "stage": str, "stage_done": bool, "stage_start": int, "step": int,
            "tilt_step": (int, type(None)), "window_start": (int, type(None)),
            "window_end": (int, type(None)),
            "steady": (dict, type(None)), "outcome": (str, type(None)),
            "bed": (dict, type(None)), "stage_clock": (dict, type(None)),
            "stage_timings": (dict, type(None)),
        }  # fmt: skip
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in record:
                if f.name in ("stage", "step"):
                    raise RunDirError("checkpoint record", f"no {f.name!r}")
                continue
            value = record[f.name]
            bad_bool = isinstance(value, bool) and types[f.name] is not bool
            if bad_bool or not isinstance(value, types[f.name]):
                raise RunDirError("checkpoint record", f"{f.name!r} is {value!r}")
            values[f.name] = value
        if values["stage"] not in STAGES:
            raise RunDirError("checkpoint record", f"unknown stage {values['stage']!r}")
        return cls(**values)


def checkpoint_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / checkpoint_name(step)


def record_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / checkpoint_record_name(step)


def _sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _record(run_dir: Path, step: int, progress: dict[str, Any]) -> dict[str, Any]:
    path = checkpoint_path(run_dir, step)
    return {"checkpoint": step, **progress, "size": path.stat().st_size, "sha256": _sha256(path)}


def write_checkpoint_record(run_dir: Path, step: int, progress: dict[str, Any]) -> dict:
    """Record a checkpoint just written: checkpoint.STEP.json and state.json get where
    the run is and the checkpoint's size and sha256. Returns the record."""
    record = _record(run_dir, step, progress)
    atomic_write_json(record_path(run_dir, step), record)
    atomic_write_json(Path(run_dir) / STATE, record)
    return record


def remove_checkpoint(run_dir: Path, step: int) -> None:
    """Delete an old checkpoint and its record."""
    checkpoint_path(run_dir, step).unlink(missing_ok=True)
    record_path(run_dir, step).unlink(missing_ok=True)


def commit_checkpoint(run_dir: Path, step: int, progress: dict[str, Any]) -> None:
    """A checkpoint LAMMPS has just written as checkpoint.STEP.restart.tmp: renamed into
    place once complete, its record written, only the newest :data:`CHECKPOINTS_KEPT`
    kept, and state.json last (so that a directory whose state.json names this
    checkpoint holds no more than CHECKPOINTS_KEPT, however the run is killed)."""
    path = checkpoint_path(run_dir, step)
    os.replace(path.with_name(path.name + ".tmp"), path)
    record = _record(run_dir, step, progress)
    atomic_write_json(record_path(run_dir, step), record)
    for old, _ in list(iter_checkpoints(run_dir))[CHECKPOINTS_KEPT:]:
        remove_checkpoint(run_dir, old)
    atomic_write_json(Path(run_dir) / STATE, record)


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint file: its step, its record (None when it has none) and, when it
    cannot be resumed from, why not (``problem``)."""

    step: int
    path: Path
    record: dict[str, Any] | None
    problem: str = ""

    @property
    def progress(self) -> Progress:
        assert self.record is not None and not self.problem
        return Progress.from_record(self.record)


def _record_problem(record: dict[str, Any] | None, step: int) -> str:
    if record is None:
        return "is not a JSON object"
    if record.get("checkpoint") != step:
        return f"names checkpoint {record.get('checkpoint')!r}"
    try:
        progress = Progress.from_record(record)
    except RunDirError as exc:
        return f"is of the wrong shape ({exc.problem})"
    if progress.step != step:
        return f"says step {progress.step}"
    return ""


def read_checkpoints(run_dir: Path, verify: bool = True) -> tuple[list[Checkpoint], list[str]]:
    """Every checkpoint of ``run_dir``, newest first, each with its record and what is
    wrong with it; and what was found wrong with state.json. A checkpoint is checked
    against its record (size always, sha256 when ``verify``); a checkpoint without a
    record of its own (written before records existed) is taken on state.json's word."""
    run_dir = Path(run_dir)
    notes: list[str] = []
    state_file = run_dir / STATE
    state = read_json(state_file)
    if state_file.exists() and state is None:
        notes.append("state.json is damaged (not a JSON object)")
    elif not state_file.exists():
        notes.append("state.json is missing")
    found = []
    for step, path in iter_checkpoints(run_dir):
        own = record_path(run_dir, step)
        record = read_json(own) if own.exists() else None
        problem = ""
        if own.exists() and record is None:
            problem = f"has a damaged record ({own.name})"
        elif record is None and state is not None and state.get("checkpoint") == step:
            record = state  # an older run: state.json is the only record
        elif record is None:
            problem = "has no record (cut short when its run was killed?)"
        if not problem:
            problem = _record_problem(record, step)
            problem = f"has a record that {problem}" if problem else ""
        if not problem and record is not None and "size" in record:
            size = path.stat().st_size
            if size != record["size"]:
                problem = f"is damaged ({size} bytes where its record says {record['size']})"
            elif verify and _sha256(path) != record.get("sha256"):
                problem = "is damaged (its sha256 differs from its record's)"
        found.append(Checkpoint(step, path, record, problem))
    if state is not None:
        named = state.get("checkpoint")
        if not _is_int(named):
            notes.append(f"state.json names checkpoint {named!r}")
        elif problem := _record_problem(state, named):
            notes.append(f"state.json {problem}")
        elif not checkpoint_path(run_dir, named).exists():
            notes.append(f"state.json names {checkpoint_name(named)}, which is missing")
    return found, notes


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)
