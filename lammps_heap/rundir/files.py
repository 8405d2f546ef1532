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
import time
from pathlib import Path
from typing import Any

STATUSES = ("running", "done", "arrested", "not_steady", "failed", "interrupted", "settled")
# settled: a shared pile's run, stopped with its checkpoint once the pile was made
# (lammps_heap.rundir.pile): finished as a pile, never a point's status.
FINISHED = ("done", "arrested", "not_steady", "failed", "settled")

# The package's own files.
SUMMARY = "summary.json"
STATE = "state.json"
CONFIG = "config.toml"
DECK = "deck.lmp"
MONITOR = "monitor.csv"
STEADY = "steady.json"
RUN_LOG = "run.log"
LOCK = "run.lock"
# A shared pile (lammps_heap.rundir.pile): PILE in the pile's run directory says what it
# is; FROM_PILE in a point's says which pile it started from.
PILE = "pile.json"
FROM_PILE = "from_pile.json"
# The analysis's (lammps_heap.analysis.results): analysis.json and its profile tables.
ANALYSIS = "analysis.json"
PROFILES_CSV = "profiles.csv"
PROFILES_CG_CSV = "profiles_cg.csv"  # the coarse-grained profiles (analyze --coarse-grain)
# The run's pictures (lammps_heap.plots.run), PNG and PDF each.
RUN_FIGURES = ("profiles", "time_series", "snapshot")
FIGURE_FILES = tuple(f"{name}.{ext}" for name in RUN_FIGURES for ext in ("png", "pdf"))

# LAMMPS's files. The deck names them (templates/heap.lmp.j2, the only LAMMPS text: a
# deck run by a stock ``lmp -in`` writes them too); tests/test_deck.py checks that it
# names these.
LAMMPS_LOG = "log.lammps"
SERIES = "series.dat"  # fix ave/time: the monitored series, from the tilt on
PROFILES = "profiles.dat"  # fix ave/chunk: one profile block per block_steps
SNAPSHOTS = "grains.dump"  # dump custom: per-grain snapshots every dump_every steps
CONTACTS = "contacts.dump"  # dump local: every contact at the same steps (output.contacts)
FINAL_DUMP = "final.dump"
FINAL_RESTART = "final.restart"
# The deck's own restart files (its ``restart`` command), written by the engine's runs as
# by a hand run (the command sets the trajectory: lammps_heap/engine/run.py); a
# resume uses the engine's checkpoints. A fresh run removes those an older run left.
HAND_RESTARTS = ("restart.a.lmp", "restart.b.lmp")
# The engine's checkpoints (templates/engine.lmp.j2 names them too) and their records.
CHECKPOINT_PREFIX = "checkpoint."


def checkpoint_name(step: int | str) -> str:
    """checkpoint.STEP.restart: the engine's checkpoint at ``step`` (``"*"``: a glob)."""
    return f"{CHECKPOINT_PREFIX}{step}.restart"


def checkpoint_record_name(step: int) -> str:
    """checkpoint.STEP.json: the record beside it (lammps_heap.rundir.checkpoints)."""
    return f"{CHECKPOINT_PREFIX}{step}.json"


# Every file of a run directory by role: summary.json's ``outputs`` (those that exist).
OUTPUTS = {
    "deck": DECK,
    "config": CONFIG,
    "log": LAMMPS_LOG,
    "run_log": RUN_LOG,
    "profiles": PROFILES,
    "series": SERIES,
    "monitor": MONITOR,
    "steady": STEADY,
    "dump": SNAPSHOTS,
    "contacts": CONTACTS,
    "final_dump": FINAL_DUMP,
    "final_restart": FINAL_RESTART,
    "state": STATE,
    "from_pile": FROM_PILE,
}
# What a fresh run replaces (besides checkpoints and the parts set aside by a resume).
RUN_FILES = (
    SUMMARY, STATE, CONFIG, DECK, MONITOR, STEADY, RUN_LOG, LAMMPS_LOG, FROM_PILE, SERIES,
    PROFILES, SNAPSHOTS, CONTACTS, FINAL_DUMP, FINAL_RESTART, *HAND_RESTARTS, ANALYSIS,
    PROFILES_CSV, PROFILES_CG_CSV, *FIGURE_FILES,
)  # fmt: skip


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


def append_run_log(run_dir: str | Path, text: str) -> None:
    """One timestamped line appended to RUN_DIR/run.log (flushed at once: the log of a run
    killed hard ends with its last event)."""
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    with open(Path(run_dir) / RUN_LOG, "a") as handle:
        handle.write(f"{stamp} {text}\n")
