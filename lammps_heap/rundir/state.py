"""What a run directory holds, and where a resume would start (:func:`inspect`)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from lammps_heap.rundir.checkpoints import (
    BLOCK_FILES,
    OLD_SUFFIX,
    Checkpoint,
    read_checkpoints,
)
from lammps_heap.rundir.files import (
    FINAL_RESTART,
    FINISHED,
    LAMMPS_LOG,
    MONITOR,
    RUN_LOG,
    STATUSES,
    SUMMARY,
    read_json,
)
from lammps_heap.rundir.lock import is_locked, lock_holder

_FINAL_STATUS_LINE = re.compile(r"\bstatus (done|arrested|not_steady|failed): ")


def finished_evidence(run_dir: Path) -> str:
    """What says that a run finished although its summary.json does not: final.restart,
    or a final status line in run.log ("" when nothing does)."""
    run_dir = Path(run_dir)
    evidence = []
    if (run_dir / FINAL_RESTART).exists():
        evidence.append(f"{FINAL_RESTART} is written")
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
                "{force=True|--force}"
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
            + "); nothing was changed: start over with {force=True|--force}"
        ))  # fmt: skip
    state_missing = "state.json is missing" in notes
    if not state_missing:  # a state.json with no checkpoint: damage, not a young run
        return Found("damaged", (
            f"nothing to resume from ({'; '.join(notes)}, no checkpoint); nothing was "
            "changed: start over with {force=True|--force}"
        ))  # fmt: skip
    started = [n for n in (LAMMPS_LOG, MONITOR) if (run_dir / n).exists()]
    data = [
        n for n in BLOCK_FILES if (run_dir / n).exists() or (run_dir / (n + OLD_SUFFIX)).exists()
    ]
    if data:
        return Found("damaged", (
            f"was stopped before its first checkpoint (no checkpoint, no state.json) but "
            f"holds data ({', '.join(data)}): nothing to resume from; nothing was changed: "
            "start over with {force=True|--force}"
        ))  # fmt: skip
    if started or status == "interrupted":
        return Found("interrupted", "stopped before its first checkpoint: starts over")
    return Found("pending")
