"""The run directory's files: their names, atomic writes, and the JSON and CSV the
package writes there (docs, "The run directory").

Python-side files are written atomically (a temporary file renamed into place), so a
crash never leaves half a summary.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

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
# The run's pictures (lammps_heap.plots.run), PNG and PDF each.
RUN_FIGURES = ("profiles", "time_series", "snapshot")
FIGURE_FILES = tuple(f"{name}.{ext}" for name in RUN_FIGURES for ext in ("png", "pdf"))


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


def read_monitor(path: str | Path, up_to: int | None = None) -> tuple[list[dict[str, float]], int]:
    """monitor.csv's rows (up to step ``up_to``; all when None), each a dict by the file's
    header, and how many lines could not be read (a damaged file loses those samples, not
    the run)."""
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return [], 0
    if not lines:
        return [], 0
    names = lines[0].split(",")
    rows, dropped = [], 0
    for line in lines[1:]:
        try:
            values = [float(v) for v in line.split(",")]
            row = dict(zip(names, values, strict=True))
            row["step"] = int(row["step"])
        except (ValueError, KeyError):
            dropped += 1
            continue
        if up_to is None or row["step"] <= up_to:
            rows.append(row)
    return rows, dropped


def monitor_text(rows: list[dict[str, float]]) -> str:
    """monitor.csv: ``step`` first, then every column in the order the rows name them (a
    row that lacks one, written before a series was added, gets NaN)."""
    names: list[str] = ["step"]
    for row in rows:
        names += [k for k in row if k not in names]
    lines = [",".join(names)]
    lines += [",".join(repr(row.get(c, math.nan)) for c in names) for row in rows]
    return "\n".join(lines) + "\n"
