"""LAMMPS's own files, read in one place: per-grain dumps, ave/time series, ave/chunk
profiles, the step blocks they are made of, and the ERROR lines of a log.

Every file a deck writes is a sequence of blocks, one per output step
(:func:`split_blocks`); the run directory cuts and joins them by step on resume
(lammps_heap.rundir.checkpoints), the analysis reads them as tables.

Readers, and why these:

- every file: the block splitter below, because a resume needs the raw lines of each block
  to cut a file back to a step (lammps_heap.rundir.checkpoints) and the raw archive keeps
  dump frames as written (lammps_heap.rundir.raw); the tables are read from those same
  blocks, so each format has one parser (``lammps.formats.AvgChunkFile`` would be a second
  one for ave/chunk files).
- per-grain dumps (``dump custom``) and per-contact dumps (``dump local`` of ``compute
  property/local`` and ``compute pair/local``, written with output.contacts): the block
  splitter and one numpy parse of each frame's rows (float64, the values as written; the
  grains sorted by id). MDAnalysis's LAMMPS ``DumpReader`` (``additional_columns``, its
  float32 positions being too coarse for a creeping grain) read the grain dumps before;
  it was dropped for being more than 2x slower (issue 21: keep it if within 2x). Measured
  on a validation point's snapshots (raw/grains.dump.xz of
  the first mu_w 0.6 replica decompressed: 30 frames of 2670 grains,
  11 columns, 8.6 MB), best of 5 with the other core busy: this reader 0.34 s,
  MDAnalysis's in a frame loop 0.88 s (2.5x; 0.93 s iterating the reader as
  AnalysisBase does), plus 0.56 s to import it; both give the same tables, values and
  dtypes. 150 frames of 2500 contacts take about 1 s.
- logs: ``lammps.formats.LogFile``, which collects a log's ERROR lines.
- profile tables (CSV) for ``analyze``: Python's csv module, strictly (:func:`read_profile_table`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from lammps_heap.errors import AnalysisError

# Kinds of block files (fix ave/time, fix ave/chunk, dump custom).
BLOCK_KINDS = ("ave_time", "ave_chunk", "dump")
_INT_COLUMNS = ("id", "type", "ix", "iy", "iz")


# ------------------------------------------------------------------ blocks
def split_blocks(text: str, kind: str) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """(header lines, [(step, lines of the block)]) of a LAMMPS output file.

    ``kind``: ``ave_time`` (a line per step), ``ave_chunk`` (a ``step nchunks total`` line
    then one row per chunk) or ``dump`` (``ITEM: TIMESTEP`` frames). A last block cut
    short by a crash is dropped.
    """
    complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    lines = complete.splitlines(keepends=True)
    return _BLOCK_READERS[kind](lines)


Blocks = tuple[list[str], list[tuple[int, list[str]]]]


def _ave_time_blocks(lines: list[str]) -> Blocks:
    header = [line for line in lines if line.startswith("#")]
    blocks = [(int(line.split()[0]), [line]) for line in lines if line.strip() and line[0] != "#"]
    return header, blocks


def _ave_chunk_blocks(lines: list[str]) -> Blocks:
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


def _dump_frames(lines: Iterable[str]) -> Iterator[tuple[int, list[str]]]:
    """(step, lines) of each complete frame of a dump (``ITEM: TIMESTEP``, 9 header lines
    with 3 box bounds, then the number of atoms or entries on the fourth); the first frame
    cut short (a line without its newline, or the next frame starting early) ends it."""
    block: list[str] = []
    size = 0
    for line in lines:
        if not line.endswith("\n") or (block and line.startswith("ITEM: TIMESTEP")):
            return
        block.append(line)
        if len(block) == 4:
            size = 9 + int(line)
        if len(block) == size:
            yield int(block[1]), block
            block, size = [], 0


def _dump_blocks(lines: list[str]) -> Blocks:
    return [], list(_dump_frames(lines))


_BLOCK_READERS = {
    "ave_time": _ave_time_blocks,
    "ave_chunk": _ave_chunk_blocks,
    "dump": _dump_blocks,
}


# ------------------------------------------------------------------ tables
def read_ave_chunk(path: str | Path) -> pd.DataFrame:
    """A ``fix ave/chunk`` file as a tidy table: one row per (step, chunk), columns named
    by the file's header (``Chunk Coord1 Ncount density/number vx ...``) plus ``step``."""

    header, blocks = split_blocks(Path(path).read_text(), "ave_chunk")
    if len(header) < 3:
        raise AnalysisError(f"{path}: not a fix ave/chunk file (no 3-line header)")
    names = header[2].lstrip("#").split()
    rows = []
    for step, block in blocks:
        values = np.loadtxt(block[1:], ndmin=2)
        rows.append(np.column_stack([np.full(len(values), step), values]))
    data = np.vstack(rows) if rows else np.empty((0, len(names) + 1))
    frame = pd.DataFrame(data, columns=["step", *names])
    frame["step"] = frame["step"].astype(np.int64)
    frame["Chunk"] = frame["Chunk"].astype(np.int64)
    return frame


def read_ave_time(path: str | Path) -> pd.DataFrame:
    """A ``fix ave/time`` file with scalar columns: one row per output step.

    The second header line names the columns (``# TimeStep c_ke ...``).
    """
    with open(path) as handle:
        handle.readline()
        names = handle.readline().lstrip("#").split()
    frame = pd.read_csv(path, sep=r"\s+", comment="#", header=None, names=names)
    return frame.rename(columns={"TimeStep": "step"})


# ------------------------------------------------------------------ dumps
def _block_values(path: Path, step: int, block: list[str], columns: int) -> np.ndarray:
    """The rows of a dump frame (after its 9 header lines) as a float array, one row per
    atom or entry."""
    rows = block[9:]
    try:
        values = np.array(" ".join(rows).split(), dtype=float)
        return values.reshape(len(rows), columns)
    except ValueError:
        raise AnalysisError(
            f"{path}: step {step} has rows that are not {columns} numbers"
        ) from None


def iter_dump(path: str | Path) -> Iterator[tuple[int, pd.DataFrame]]:
    """Frames of a LAMMPS ``dump custom`` text file: (timestep, table of per-grain columns,
    in the file's order, one row per grain sorted by id; ids, types and image flags as
    integers). Read a frame at a time (module doc); a last frame cut short by a crash is
    left out."""
    path = Path(path)
    with open(path) as handle:
        for step, block in _dump_frames(handle):
            columns = block[8].split()[2:]
            values = _block_values(path, step, block, len(columns))
            if "id" in columns:
                values = values[np.argsort(values[:, columns.index("id")], kind="stable")]
            frame = pd.DataFrame(values, columns=columns)
            for name in _INT_COLUMNS:
                if name in frame:
                    frame[name] = frame[name].round().astype(int)
            yield step, frame


def read_dump(path: str | Path) -> list[tuple[int, pd.DataFrame]]:
    """Every frame of a dump file (see :func:`iter_dump`)."""
    return list(iter_dump(path))


def read_snapshots(path: str | Path, first_step: int, last_step: int) -> list[pd.DataFrame]:
    """Per-grain snapshots of a dump with first_step < step <= last_step (each frame's
    step in ``frame.attrs["step"]``)."""
    frames = []
    for step, frame in iter_dump(path):
        if first_step < step <= last_step:
            frame.attrs["step"] = step
            frames.append(frame)
    return frames


# ------------------------------------------------------------------ contacts
# The columns of contacts.dump (templates/heap.lmp.j2, output.contacts), in order after
# ``index``: the two grains, the branch vector x_i - x_j (minimum image), the normal and
# the tangential parts of the force on grain i.
CONTACT_COLUMNS = ("id_i", "id_j", "bx", "by", "bz", "fnx", "fny", "fnz", "ftx", "fty", "ftz")


def iter_contacts(path: str | Path) -> Iterator[tuple[int, pd.DataFrame]]:
    """Frames of a contacts.dump (``dump local``): (timestep, table with
    :data:`CONTACT_COLUMNS`, one row per contact). A last frame cut short is left out."""
    path = Path(path)
    with open(path) as handle:
        for step, block in _dump_frames(handle):
            names = block[8].split()[2:]
            if len(names) != 1 + len(CONTACT_COLUMNS):
                raise AnalysisError(
                    f"{path}: step {step} has columns {names}, not the contact dump's "
                    f"index + {len(CONTACT_COLUMNS)}"
                )
            values = _block_values(path, step, block, len(names))
            frame = pd.DataFrame(values[:, 1:], columns=list(CONTACT_COLUMNS))
            frame["id_i"] = frame["id_i"].round().astype(np.int64)
            frame["id_j"] = frame["id_j"].round().astype(np.int64)
            yield step, frame


def read_contacts(path: str | Path, first_step: int, last_step: int) -> dict[int, pd.DataFrame]:
    """Contact frames of a contacts.dump with first_step < step <= last_step, by step."""
    return {s: f for s, f in iter_contacts(path) if first_step < s <= last_step}


# ------------------------------------------------------------------ logs
def log_errors(path: str | Path) -> list[str]:
    """The ERROR lines of a LAMMPS log (``lammps.formats.LogFile``); [] when the log is
    missing or unreadable."""
    try:
        from lammps.formats import LogFile

        return [line.strip() for line in LogFile(str(path)).errors if line.startswith("ERROR")]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, RuntimeError):
        return []


# ------------------------------------------------------------------ profile tables
# A user's (or a run's own profiles.csv) table of depth profiles for `analyze`: columns
# that must hold finite numbers, and those that are standard errors.
TABLE_NUMBERS = ("y", "phi", "vx", "mu", "inertial_number")
TABLE_ERRORS = ("vx_err", "phi_err", "mu_err")
TABLE_MIN_DEPTHS = 4  # the fewest distinct y a fit can use (analysis.fits.MIN_POINTS)


def read_profile_table(path: str | Path) -> pd.DataFrame:
    """A profile table for ``analyze``, read strictly: UTF-8 CSV (a byte-order mark is
    dropped), a header and rows at at least 4 distinct y, every row as long as the header
    (a ragged row would shift columns), finite numbers in the columns the fits use,
    standard errors >= 0 (a frozen bed bin has zero velocity and zero error: the fits
    floor the weights, lammps_heap.analysis.fits). AnalysisError otherwise."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise AnalysisError(f"{path}: not a text (UTF-8) CSV table") from None
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot be read: {exc.strerror}") from None
    try:
        rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), 1) if row]
    except csv.Error as exc:
        raise AnalysisError(f"{path}: not a CSV table ({exc})") from None
    if not rows:
        raise AnalysisError(f"{path}: the table is empty (no header, no rows)")
    (_, header), body = rows[0], rows[1:]
    header = [name.strip() for name in header]
    if not body:
        raise AnalysisError(f"{path}: the table has a header but no rows")
    if len(set(header)) != len(header):
        raise AnalysisError(f"{path}: the header names a column twice: {','.join(header)}")
    for line, row in body:
        if len(row) != len(header):
            raise AnalysisError(
                f"{path}: line {line} has {len(row)} fields where the header has "
                f"{len(header)} (a ragged table)"
            )
    table = pd.DataFrame([row for _, row in body], columns=header)
    for name in (*TABLE_NUMBERS, *TABLE_ERRORS):
        if name not in table:
            continue
        values = pd.to_numeric(table[name].str.strip(), errors="coerce")
        bad = ~pd.Series(values.map(math.isfinite), index=table.index, dtype=bool)
        if name in TABLE_ERRORS:
            bad |= values.fillna(0) < 0
        if bad.any():
            i = int(bad.to_numpy().argmax())
            rule = (
                "must be >= 0 (a standard error)"
                if name in TABLE_ERRORS
                else "must be a finite number"
            )
            raise AnalysisError(
                f"{path}: line {body[i][0]}: {name} = {table[name].iloc[i]!r} {rule}"
            )
        table[name] = values
    if "y" in table and table["y"].nunique() < TABLE_MIN_DEPTHS:
        raise AnalysisError(
            f"{path}: the table has {table['y'].nunique()} distinct y "
            f"({len(table)} rows): the fits need rows at {TABLE_MIN_DEPTHS} or more depths"
        )
    return table
