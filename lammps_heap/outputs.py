"""Readers for the raw files a deck writes: per-grain dumps and ave/time series.

Profiles (fix ave/chunk) are read by the profiles module; these are the plain tables.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd


def iter_dump(path: str | Path) -> Iterator[tuple[int, pd.DataFrame]]:
    """Frames of a LAMMPS ``dump custom`` text file: (timestep, table of per-grain columns)."""
    with open(path) as handle:
        while True:
            line = handle.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                continue
            step = int(handle.readline())
            handle.readline()  # ITEM: NUMBER OF ATOMS
            n = int(handle.readline())
            header = handle.readline()  # ITEM: BOX BOUNDS
            for _ in range(3 if "BOX BOUNDS" in header else 0):
                handle.readline()
            columns = handle.readline().split()[2:]
            rows = [handle.readline() for _ in range(n)]
            data = np.loadtxt(rows, ndmin=2) if n else np.empty((0, len(columns)))
            frame = pd.DataFrame(data, columns=columns)
            for name in ("id", "type"):
                if name in frame:
                    frame[name] = frame[name].astype(int)
            yield step, frame


def read_dump(path: str | Path) -> list[tuple[int, pd.DataFrame]]:
    """Every frame of a dump file (see :func:`iter_dump`)."""
    return list(iter_dump(path))


def read_ave_time(path: str | Path) -> pd.DataFrame:
    """A ``fix ave/time`` file with scalar columns: one row per output step.

    The second header line names the columns (``# TimeStep c_ke ...``).
    """
    with open(path) as handle:
        handle.readline()
        names = handle.readline().lstrip("#").split()
    frame = pd.read_csv(path, sep=r"\s+", comment="#", header=None, names=names)
    return frame.rename(columns={"TimeStep": "step"})
