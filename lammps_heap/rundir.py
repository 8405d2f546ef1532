"""The run directory: atomic writes, the summary, and the step-blocked output files.

A run directory holds everything about one parameter point (README, "Run directory").
Python-side files are written atomically (a temporary file renamed into place), so a
crash never leaves half a summary. LAMMPS's own output files (series.dat, profiles.dat,
grains.dump) are made of blocks, one per output step; when a run resumes from a
checkpoint at step S, the blocks after S are dropped from the old files and the new
blocks appended, so the result is what a straight run would have written.

Each checkpoint has a record beside it (checkpoint.STEP.json: where the run was, and the
checkpoint's size and sha256), so a resume can tell a damaged checkpoint from a good one
and needs no state.json; :func:`inspect` says what a directory holds and where a resume
would start, without changing anything.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from lammps_heap.deck import STAGES
from lammps_heap.errors import RunDirError, RunInProgress

STATUSES = ("running", "done", "arrested", "not_steady", "failed", "interrupted")
FINISHED = ("done", "arrested", "not_steady", "failed")

SUMMARY = "summary.json"
STATE = "state.json"
CONFIG = "config.toml"
DECK = "deck.lmp"
MONITOR = "monitor.csv"
STEADY = "steady.json"
RUN_LOG = "run.log"
LOCK = "run.lock"
# LAMMPS output files made of step blocks, and the format of each.
BLOCK_FILES = {"series.dat": "ave_time", "profiles.dat": "ave_chunk", "grains.dump": "dump"}
OLD_SUFFIX = ".before-resume"


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same directory."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_json(path: str | Path, data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def read_json(path: str | Path) -> dict[str, Any] | None:
    """A JSON object from ``path``; None when it is missing, unreadable or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def split_blocks(text: str, kind: str) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """(header lines, [(step, lines of the block)]) of a LAMMPS output file.

    ``kind``: ``ave_time`` (a line per step), ``ave_chunk`` (a ``step nchunks total`` line
    then one row per chunk) or ``dump`` (``ITEM: TIMESTEP`` frames). A last block cut
    short by a crash is dropped.
    """
    complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    lines = complete.splitlines(keepends=True)
    return _BLOCK_READERS[kind](lines)


def _ave_time_blocks(lines: list[str]):
    header = [line for line in lines if line.startswith("#")]
    blocks = [(int(line.split()[0]), [line]) for line in lines if line.strip() and line[0] != "#"]
    return header, blocks


def _ave_chunk_blocks(lines: list[str]):
    header = [line for line in lines[:3] if line.startswith("#")]
    blocks, i = [], len(header)
    while i < len(lines):
        fields = lines[i].split()
        step, nchunks = int(fields[0]), int(fields[1])
        block = lines[i : i + 1 + nchunks]
        if len(block) < 1 + nchunks:
            break
        blocks.append((step, block))
        i += 1 + nchunks
    return header, blocks


def _dump_blocks(lines: list[str]):
    starts = [i for i, line in enumerate(lines) if line.startswith("ITEM: TIMESTEP")]
    blocks = []
    for k, start in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(lines)
        block = lines[start:end]
        if len(block) < 4:
            break
        n_atoms = int(block[3])
        if len(block) < 9 + n_atoms:  # 9 header lines (3 box bounds) then the atoms
            break
        blocks.append((int(block[1]), block))
    return [], blocks


_BLOCK_READERS = {
    "ave_time": _ave_time_blocks,
    "ave_chunk": _ave_chunk_blocks,
    "dump": _dump_blocks,
}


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
    for path in run_dir.glob("checkpoint.*.restart"):
        try:
            found.append((int(path.name.split(".")[1]), path))
        except (IndexError, ValueError):
            continue
    yield from sorted(found, reverse=True)


@contextmanager
def locked(run_dir: str | Path, create: bool = True) -> Iterator[Path]:
    """Hold ``run_dir``'s lock for the life of the block: one writer per run directory.

    The lock is an OS-level ``flock`` on ``run.lock`` (released by the kernel when the
    holder dies, however it dies), so a directory whose lock is free holds no live run,
    whatever its state.json says. The holder's pid is written into the file; a second
    writer gets :class:`RunInProgress` naming it. ``create``: make the directory if it
    does not exist (a fresh run); else it must exist (a resume).
    """
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirError(str(run_dir), "exists and is not a directory")
    if not run_dir.exists():
        if not create:
            raise RunDirError(str(run_dir), "no such run directory")
        try:
            run_dir.mkdir(parents=True)
        except OSError as exc:
            raise RunDirError(str(run_dir), f"cannot be made: {exc.strerror}") from None
    path = run_dir / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise RunDirError(str(run_dir), f"cannot open its lock: {exc.strerror}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunInProgress(str(run_dir), lock_holder(run_dir)) from None
        except OSError as exc:  # e.g. Lustre mounted without -o flock
            raise RunDirError(
                str(run_dir), f"cannot be locked: {exc.strerror} (the filesystem must support "
                "flock: README, \"Where it runs\")",
            ) from None  # fmt: skip
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            yield run_dir
        finally:
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def lock_holder(run_dir: str | Path) -> int | None:
    """The pid written by the live holder of ``run_dir``'s lock, or None if unreadable."""
    try:
        return int((Path(run_dir) / LOCK).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def is_locked(run_dir: str | Path) -> bool:
    """True when a live process holds ``run_dir``'s lock (it is running there now)."""
    path = Path(run_dir) / LOCK
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # no flock on this filesystem: no run can hold a lock here either
        return False
    finally:
        os.close(fd)  # closing drops a lock we may have taken
    return False


# --------------------------------------------------------------------------- checkpoints
DAMAGED_SUFFIX = ".damaged"
_FINAL_STATUS_LINE = re.compile(r"\bstatus (done|arrested|not_steady|failed): ")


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

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> Progress:
        """The progress saved in a checkpoint record; ValueError when it is not one."""
        types = {
            "stage": str, "stage_done": bool, "stage_start": int, "step": int,
            "tilt_step": (int, type(None)), "window_start": (int, type(None)),
            "window_end": (int, type(None)),
            "steady": (dict, type(None)), "outcome": (str, type(None)),
            "bed": (dict, type(None)),
        }  # fmt: skip
        values = {}
        for f in fields(cls):
            if f.name not in record:
                if f.name in ("stage", "step"):
                    raise ValueError(f"no {f.name!r}")
                continue
            value = record[f.name]
            bad_bool = isinstance(value, bool) and types[f.name] is not bool
            if bad_bool or not isinstance(value, types[f.name]):
                raise ValueError(f"{f.name!r} is {value!r}")
            values[f.name] = value
        if values["stage"] not in STAGES:
            raise ValueError(f"unknown stage {values['stage']!r}")
        return cls(**values)


def checkpoint_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / f"checkpoint.{step}.restart"


def record_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / f"checkpoint.{step}.json"


def _sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def write_checkpoint_record(run_dir: Path, step: int, progress: dict[str, Any]) -> dict:
    """Record a checkpoint just written: checkpoint.STEP.json and state.json get where
    the run is and the checkpoint's size and sha256. Returns the record."""
    path = checkpoint_path(run_dir, step)
    record = {
        "checkpoint": step,
        **progress,
        "size": path.stat().st_size,
        "sha256": _sha256(path),
    }
    atomic_write_json(record_path(run_dir, step), record)
    atomic_write_json(Path(run_dir) / STATE, record)
    return record


def remove_checkpoint(run_dir: Path, step: int) -> None:
    """Delete an old checkpoint and its record (the engine keeps the newest two)."""
    checkpoint_path(run_dir, step).unlink(missing_ok=True)
    record_path(run_dir, step).unlink(missing_ok=True)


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
    except ValueError as exc:
        return f"is of the wrong shape ({exc})"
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
        step = state.get("checkpoint")
        problem = _record_problem(state, step) if _is_int(step) else f"names checkpoint {step!r}"
        if problem:
            notes.append(f"state.json {problem}")
        elif not checkpoint_path(run_dir, step).exists():
            notes.append(f"state.json names checkpoint.{step}.restart, which is missing")
    return found, notes


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def finished_evidence(run_dir: Path) -> str:
    """What says that a run finished although its summary.json does not: final.restart,
    or a final status line in run.log ("" when nothing does)."""
    run_dir = Path(run_dir)
    evidence = []
    if (run_dir / "final.restart").exists():
        evidence.append("final.restart is written")
    try:
        lines = (run_dir / RUN_LOG).read_text(errors="replace").splitlines()
    except OSError:
        lines = []
    for line in reversed(lines):
        if " status " in line:
            match = _FINAL_STATUS_LINE.search(line)
            if match:
                evidence.append(f"run.log says status {match.group(1)}")
            break
    return " and ".join(evidence)


@dataclass(frozen=True)
class Found:
    """What a run directory holds (:func:`inspect`).

    ``status``: ``pending`` (nothing run), ``running`` (locked by a live process),
    ``interrupted`` (resumable: from ``resume``, or from step 0 when that is None and
    there is nothing to lose), ``damaged`` (cannot go on without starting over), or the
    finished status of its summary. ``note`` says what was found and what to do;
    ``findings`` lists what a resume skips (damaged checkpoints, state.json).
    """

    status: str
    note: str = ""
    resume: Checkpoint | None = None
    findings: tuple[str, ...] = field(default_factory=tuple)
    skipped: tuple[Checkpoint, ...] = field(default_factory=tuple)


def inspect(run_dir: str | Path, *, check_lock: bool = True, verify: bool = True) -> Found:
    """What ``run_dir`` holds and where a resume would start; changes nothing.

    The order matters: a live run is left alone; a readable summary says how a run ended;
    a run that finished but lost its summary is ``damaged`` (never silently rerun); else
    the newest checkpoint that matches its record is where a resume starts.
    """
    run_dir = Path(run_dir)
    if check_lock and is_locked(run_dir):
        pid = lock_holder(run_dir)
        who = f"pid {pid}" if pid is not None else "pid unknown"
        return Found("running", f"run in progress ({who}): left alone")
    summary_file = run_dir / SUMMARY
    summary = read_json(summary_file)
    status = (summary or {}).get("status")
    if status in FINISHED:
        return Found(status, str((summary or {}).get("message", "")))
    summary_note = ""
    if summary_file.exists() and status not in STATUSES:
        summary_note = "summary.json is damaged"
    elif not summary_file.exists():
        summary_note = "summary.json is missing"
    if status != "interrupted":
        evidence = finished_evidence(run_dir)
        if evidence:
            return Found("damaged", (
                f"holds a run that finished ({evidence}) but {summary_note}; nothing was "
                "changed: analyse its files as they are, or run it again from step 0 with "
                "--force"
            ))  # fmt: skip
    checkpoints, notes = read_checkpoints(run_dir, verify=verify)
    skipped: list[Checkpoint] = []
    for cp in checkpoints:
        if not cp.problem:
            findings = [*notes, *(f"{c.path.name} {c.problem}" for c in skipped)]
            return Found("interrupted", resume=cp, findings=tuple(findings),
                         skipped=tuple(skipped))  # fmt: skip
        skipped.append(cp)
    if checkpoints:
        problems = "; ".join(f"{c.path.name} {c.problem}" for c in checkpoints)
        return Found("damaged", (
            f"no readable checkpoint to resume from ({problems}"
            + "".join(f"; {n}" for n in notes)
            + "); nothing was changed: start over with --force"
        ))  # fmt: skip
    state_missing = "state.json is missing" in notes
    if not state_missing:  # a state.json with no checkpoint: damage, not a young run
        return Found("damaged", (
            f"nothing to resume from ({'; '.join(notes)}, no checkpoint); nothing was "
            "changed: start over with --force"
        ))  # fmt: skip
    started = [n for n in ("log.lammps", MONITOR) if (run_dir / n).exists()]
    data = [
        n for n in BLOCK_FILES if (run_dir / n).exists() or (run_dir / (n + OLD_SUFFIX)).exists()
    ]
    if data:
        return Found("damaged", (
            f"was stopped before its first checkpoint (no checkpoint, no state.json) but "
            f"holds data ({', '.join(data)}): nothing to resume from; nothing was changed: "
            "start over with --force"
        ))  # fmt: skip
    if started or status == "interrupted":
        return Found("interrupted", "stopped before its first checkpoint: starts over")
    return Found("pending")
