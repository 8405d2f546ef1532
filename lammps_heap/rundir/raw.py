"""A point's raw data, compressed so that it can be committed and analysed again from a
fresh clone: every profile block and the snapshots of the averaging window.

The run leaves ``profiles.dat`` (``fix ave/chunk``, one block per block_steps from the
tilt on) and ``grains.dump`` (per-grain snapshots) in its directory, tens of MB a point.
:func:`pack` writes into ``raw/``:

- ``profiles.dat.xz``: profiles.dat whole (every block from the tilt on: the averaging
  window, its jackknife, and the transient for how the creep ages);
- ``grains.dump.xz``: the snapshots of the averaging window, reduced to the columns the
  analysis reads (:data:`SNAPSHOT_COLUMNS`: ids, type, positions including z and the image
  flag, radius, mass, velocities), the values as LAMMPS wrote them (``%.10g``).

About 1 MB and 3 MB for a 2670-grain point of the validation study (xz, preset 9).
:func:`raw_files` hands the analysis the live files where they are, else the archives
decompressed into a temporary directory, so that one reader serves both.
"""

from __future__ import annotations

import contextlib
import lzma
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from lammps_heap.errors import RunDirError
from lammps_heap.outputs import split_blocks
from lammps_heap.rundir.files import PROFILES, SNAPSHOTS, atomic_write_text

RAW_DIR = "raw"
ARCHIVES = {PROFILES: f"{RAW_DIR}/{PROFILES}.xz", SNAPSHOTS: f"{RAW_DIR}/{SNAPSHOTS}.xz"}
SNAPSHOT_COLUMNS = ("id", "type", "x", "y", "z", "ix", "radius", "mass", "vx", "vy", "vz")
XZ_PRESET = 9


def _write_xz(path: Path, text: str) -> int:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with lzma.open(tmp, "wt", preset=XZ_PRESET) as handle:
        handle.write(text)
    os.replace(tmp, path)
    return path.stat().st_size


def reduce_dump(text: str, first_step: int, last_step: int) -> str:
    """The frames of a dump text with first_step < step <= last_step, each atom line cut
    to :data:`SNAPSHOT_COLUMNS` (in that order). RunDirError when a frame lacks one."""
    _, blocks = split_blocks(text, "dump")
    out: list[str] = []
    for step, block in blocks:
        if not first_step < step <= last_step:
            continue
        names = block[8].split()[2:]
        missing = [c for c in SNAPSHOT_COLUMNS if c not in names]
        if missing:
            raise RunDirError(SNAPSHOTS, f"step {step} has no column {', '.join(missing)}")
        keep = [names.index(c) for c in SNAPSHOT_COLUMNS]
        out += block[:8]
        out.append("ITEM: ATOMS " + " ".join(SNAPSHOT_COLUMNS) + "\n")
        for line in block[9:]:
            fields = line.split()
            out.append(" ".join(fields[k] for k in keep) + "\n")
    return "".join(out)


def pack(run_dir: str | Path, window: tuple[int, int]) -> dict[str, int]:
    """Write raw/profiles.dat.xz (every block) and raw/grains.dump.xz (the snapshots with
    window[0] < step <= window[1], reduced) from the live files of ``run_dir``; returns
    the archives' sizes in bytes. The live files are left as they are."""
    run_dir = Path(run_dir)
    sizes = {}
    live = run_dir / PROFILES
    if not live.exists():
        raise RunDirError(str(run_dir), f"has no {PROFILES} to pack")
    sizes[ARCHIVES[PROFILES]] = _write_xz(run_dir / ARCHIVES[PROFILES], live.read_text())
    dump = run_dir / SNAPSHOTS
    if dump.exists():
        reduced = reduce_dump(dump.read_text(), *window)
        sizes[ARCHIVES[SNAPSHOTS]] = _write_xz(run_dir / ARCHIVES[SNAPSHOTS], reduced)
    atomic_write_text(
        run_dir / RAW_DIR / "README.txt",
        f"Raw data of this point for `lammps-heap analyze` (lammps_heap.rundir.raw):\n"
        f"{PROFILES}.xz: every profile block of {PROFILES}; {SNAPSHOTS}.xz: the snapshots "
        f"of steps ({window[0]}, {window[1]}], columns {' '.join(SNAPSHOT_COLUMNS)}.\n",
    )
    return sizes


def has_profiles(run_dir: str | Path) -> bool:
    """Whether the run directory has profile blocks, live or archived."""
    run_dir = Path(run_dir)
    return (run_dir / PROFILES).exists() or (run_dir / ARCHIVES[PROFILES]).exists()


@contextlib.contextmanager
def raw_files(run_dir: str | Path) -> Iterator[dict[str, Path | None]]:
    """{"profiles.dat": path, "grains.dump": path or None}: the live files of ``run_dir``
    where they exist, else its archives (raw/*.xz) decompressed into a temporary
    directory that is removed afterwards."""
    run_dir = Path(run_dir)
    with tempfile.TemporaryDirectory(prefix="lammps-heap-raw-") as tmp:
        found: dict[str, Path | None] = {}
        for name, archive in ARCHIVES.items():
            live, packed = run_dir / name, run_dir / archive
            if live.exists():
                found[name] = live
            elif packed.exists():
                target = Path(tmp) / name
                try:
                    with lzma.open(packed, "rt") as handle:
                        target.write_text(handle.read())
                except (lzma.LZMAError, EOFError, OSError) as exc:
                    raise RunDirError(str(run_dir), f"{archive} cannot be read ({exc})") from None
                found[name] = target
            else:
                found[name] = None
        yield found
