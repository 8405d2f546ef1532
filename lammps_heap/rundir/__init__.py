"""The run directory: one parameter point's files (docs, "The run directory").

- :mod:`~lammps_heap.rundir.files`: file names, atomic writes, the JSON and CSV written there;
- :mod:`~lammps_heap.rundir.lock`: one writer per run directory (``flock``);
- :mod:`~lammps_heap.rundir.checkpoints`: checkpoints, their records, and the step-blocked
  output files a resume cuts back;
- :mod:`~lammps_heap.rundir.state`: what a directory holds and where a resume would start;
- :mod:`~lammps_heap.rundir.summary`: summary.json: its document, and
  :class:`RunSummary`, the typed view of it;
- :mod:`~lammps_heap.rundir.lifecycle`: a directory made ready for a fresh run or a
  resume, and closed with its summary;
- :mod:`~lammps_heap.rundir.pile`: a pile settled once in its own run directory, and a
  point's directory started from its checkpoint;
- :mod:`~lammps_heap.rundir.raw`: a point's raw data compressed to be committed.

The engine writes a run directory, the analysis, the sweep and the figures read it: it sits
below all of them.
"""

from __future__ import annotations

from lammps_heap.rundir.checkpoints import (
    BLOCK_FILES,
    CHECKPOINTS_KEPT,
    DAMAGED_SUFFIX,
    OLD_SUFFIX,
    Checkpoint,
    Progress,
    checkpoint_path,
    commit_checkpoint,
    iter_checkpoints,
    merge_after_resume,
    read_checkpoints,
    record_path,
    remove_checkpoint,
    set_aside_for_resume,
    write_checkpoint_record,
)
from lammps_heap.rundir.files import (
    ANALYSIS,
    CHECKPOINT_PREFIX,
    CONFIG,
    CONTACTS,
    DECK,
    FIGURE_FILES,
    FINAL_DUMP,
    FINAL_RESTART,
    FINISHED,
    FROM_PILE,
    HAND_RESTARTS,
    LAMMPS_LOG,
    LOCK,
    MONITOR,
    OUTPUTS,
    PILE,
    PROFILES,
    PROFILES_CG_CSV,
    PROFILES_CSV,
    RUN_FIGURES,
    RUN_FILES,
    RUN_LOG,
    SERIES,
    SNAPSHOTS,
    STATE,
    STATUSES,
    STEADY,
    SUMMARY,
    append_run_log,
    atomic_write_json,
    atomic_write_text,
    checkpoint_name,
    checkpoint_record_name,
    monitor_text,
    read_json,
    read_monitor,
)
from lammps_heap.rundir.lifecycle import finish_run, plan_run, prepare_run_dir
from lammps_heap.rundir.lock import is_locked, lock_holder, locked
from lammps_heap.rundir.pile import (
    PILE_STOP,
    has_pile,
    mark_pile,
    pile_checkpoint,
    pile_origin,
    pile_stop_after,
    seed_from_pile,
)
from lammps_heap.rundir.state import Found, finished_evidence, inspect
from lammps_heap.rundir.summary import (
    RunSummary,
    lammps_version,
    summary_document,
    timings_with_pile,
)

__all__ = [
    "ANALYSIS",
    "BLOCK_FILES",
    "CHECKPOINTS_KEPT",
    "CHECKPOINT_PREFIX",
    "CONFIG",
    "CONTACTS",
    "DAMAGED_SUFFIX",
    "DECK",
    "FIGURE_FILES",
    "FINAL_DUMP",
    "FINAL_RESTART",
    "FINISHED",
    "FROM_PILE",
    "HAND_RESTARTS",
    "LAMMPS_LOG",
    "LOCK",
    "MONITOR",
    "OLD_SUFFIX",
    "OUTPUTS",
    "PILE",
    "PILE_STOP",
    "PROFILES",
    "PROFILES_CG_CSV",
    "PROFILES_CSV",
    "RUN_FIGURES",
    "RUN_FILES",
    "RUN_LOG",
    "SERIES",
    "SNAPSHOTS",
    "STATE",
    "STATUSES",
    "STEADY",
    "SUMMARY",
    "Checkpoint",
    "Found",
    "Progress",
    "RunSummary",
    "append_run_log",
    "atomic_write_json",
    "atomic_write_text",
    "checkpoint_name",
    "checkpoint_path",
    "checkpoint_record_name",
    "commit_checkpoint",
    "finish_run",
    "finished_evidence",
    "has_pile",
    "inspect",
    "is_locked",
    "iter_checkpoints",
    "lammps_version",
    "lock_holder",
    "locked",
    "mark_pile",
    "merge_after_resume",
    "monitor_text",
    "pile_checkpoint",
    "pile_origin",
    "pile_stop_after",
    "plan_run",
    "prepare_run_dir",
    "read_checkpoints",
    "read_json",
    "read_monitor",
    "record_path",
    "remove_checkpoint",
    "seed_from_pile",
    "set_aside_for_resume",
    "summary_document",
    "timings_with_pile",
    "write_checkpoint_record",
]
