"""One writer per run directory: an OS-level ``flock`` on RUN_DIR/run.lock."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from lammps_heap.errors import RunDirError, RunInProgress
from lammps_heap.rundir.files import LOCK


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
                "flock: docs/sweeps.md, \"Where it runs\")",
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
