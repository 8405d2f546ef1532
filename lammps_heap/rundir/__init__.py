"""The run directory: one parameter point's files (docs, "The run directory").

- :mod:`~lammps_heap.rundir.files`: file names, atomic writes, the JSON and CSV written there;
- :mod:`~lammps_heap.rundir.lock`: one writer per run directory (``flock``);
- :mod:`~lammps_heap.rundir.checkpoints`: checkpoints, their records, and the step-blocked
  output files a resume cuts back;
- :mod:`~lammps_heap.rundir.state`: what a directory holds and where a resume would start;
- :mod:`~lammps_heap.rundir.summary`: :class:`RunSummary`, the typed summary.json.

The engine writes a run directory, the analysis, the sweep and the figures read it: it sits
below all of them.
"""

from __future__ import annotations

from lammps_heap.rundir.checkpoints import (
    BLOCK_FILES,
    DAMAGED_SUFFIX,
    OLD_SUFFIX,
    Checkpoint,
    Progress,
    checkpoint_path,
    iter_checkpoints,
    merge_after_resume,
    read_checkpoints,
    record_path,
    remove_checkpoint,
    set_aside_for_resume,
    write_checkpoint_record,
)
from lammps_heap.rundir.files import (
    CONFIG,
    DECK,
    FIGURE_FILES,
    FINISHED,
    LOCK,
    MONITOR,
    RUN_FIGURES,
    RUN_LOG,
    STATE,
    STATUSES,
    STEADY,
    SUMMARY,
    atomic_write_json,
    atomic_write_text,
    monitor_text,
    read_json,
    read_monitor,
)
from lammps_heap.rundir.lock import is_locked, lock_holder, locked
from lammps_heap.rundir.state import Found, finished_evidence, inspect
from lammps_heap.rundir.summary import RunSummary

__all__ = [
    "BLOCK_FILES",
    "CONFIG",
    "DAMAGED_SUFFIX",
    "DECK",
    "FIGURE_FILES",
    "FINISHED",
    "LOCK",
    "MONITOR",
    "OLD_SUFFIX",
    "RUN_FIGURES",
    "RUN_LOG",
    "STATE",
    "STATUSES",
    "STEADY",
    "SUMMARY",
    "Checkpoint",
    "Found",
    "Progress",
    "RunSummary",
    "atomic_write_json",
    "atomic_write_text",
    "checkpoint_path",
    "finished_evidence",
    "inspect",
    "is_locked",
    "iter_checkpoints",
    "lock_holder",
    "locked",
    "merge_after_resume",
    "monitor_text",
    "read_checkpoints",
    "read_json",
    "read_monitor",
    "record_path",
    "remove_checkpoint",
    "set_aside_for_resume",
    "write_checkpoint_record",
]
