"""The run directory: atomic writes, the summary, and the step-blocked output files.

A run directory holds everything about one parameter point (README, "Run directory").
Python-side files are written atomically (a temporary file renamed into place), so a
crash never leaves half a summary. LAMMPS's own output files (series.dat, profiles.dat,
grains.dump) are made of blocks, one per output step; when a run resumes from a
checkpoint at step S, the blocks after S are dropped from the old files and the new
blocks appended, so the result is what a straight run would have written.
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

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
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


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
    finally:
        os.close(fd)  # closing drops a lock we may have taken
    return False
