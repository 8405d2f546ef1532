"""A run directory's life around a run: made ready for a fresh run (:func:`prepare_run_dir`)
or for a resume (:func:`plan_run`), and closed with its summary (:func:`finish_run`).

The engine (lammps_heap.engine.run) drives LAMMPS between the two; the lock that keeps one
writer per directory is :func:`~lammps_heap.rundir.lock.locked`, held by
:func:`lammps_heap.run_point` for the whole run.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any

from lammps_heap._version import __version__
from lammps_heap.config import SimulationConfig, load_config, to_toml
from lammps_heap.deck import render_deck
from lammps_heap.errors import ConfigError, RunDirError
from lammps_heap.rundir.checkpoints import (
    BLOCK_FILES,
    DAMAGED_SUFFIX,
    OLD_SUFFIX,
    merge_after_resume,
)
from lammps_heap.rundir.files import (
    CHECKPOINT_PREFIX,
    CONFIG,
    DECK,
    FINISHED,
    MONITOR,
    OUTPUTS,
    RUN_FILES,
    RUN_LOG,
    SUMMARY,
    append_run_log,
    atomic_write_json,
    atomic_write_text,
    monitor_text,
)
from lammps_heap.rundir.state import inspect
from lammps_heap.rundir.summary import RunSummary, lammps_version

logger = logging.getLogger(__name__)


def prepare_run_dir(
    config: SimulationConfig, run_dir: Path, force: bool, keep_log: bool = False
) -> None:
    """Make ``run_dir`` ready for a fresh run: refuse to overwrite anything that holds a
    run (finished, interrupted or damaged) unless ``force``; write the deck and the
    resolved configuration. ``keep_log``: keep run.log (a resume that starts over)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    found = inspect(run_dir, check_lock=False, verify=False)
    if found.status != "pending" and not force:
        if found.status == "interrupted":
            hint = "resume it ({resume=True|--resume}) or start over ({force=True|--force})"
        elif found.status == "damaged":
            hint = f"{found.note}"
        else:
            hint = "overwrite it with {force=True|--force}"
        raise ConfigError(
            "{run_dir|--out}", str(run_dir), f"holds a run with status {found.status}; {hint}"
        )
    for name in RUN_FILES:
        if not (keep_log and name == RUN_LOG):
            (run_dir / name).unlink(missing_ok=True)
    for name in BLOCK_FILES:
        (run_dir / (name + OLD_SUFFIX)).unlink(missing_ok=True)
    # checkpoints, their records, damaged ones set aside
    for path in run_dir.glob(f"{CHECKPOINT_PREFIX}*"):
        path.unlink()
    header = {
        "lammps_heap": __version__,
        "lammps": lammps_version(),
        "seed": config.protocol.seed,
        "python": sys.version.split()[0],
    }
    atomic_write_text(run_dir / CONFIG, to_toml(config, header=header))
    atomic_write_text(run_dir / DECK, render_deck(config))


def plan_run(
    config: SimulationConfig | None, run_dir: str | Path, *, resume: bool, force: bool = False
) -> tuple[SimulationConfig, Path, bool]:
    """Get ``run_dir`` ready and say how to go on: (config, run_dir, resume?).

    A fresh run writes the deck and the resolved configuration (refusing a directory
    that holds a run unless ``force``). A resume reloads the configuration that ran and
    goes on from the newest checkpoint that matches its record, setting damaged newer
    ones aside (``NAME.damaged``); it starts over only when the run stopped before its
    first checkpoint with nothing to lose, and refuses (RunDirError, nothing changed) a
    run it cannot go on with: finished but without a readable summary, or with no
    readable checkpoint. What it finds and does goes to run.log and stderr.
    """
    run_dir = Path(run_dir)
    if not resume:
        if config is None:
            raise ConfigError("config", None, "a fresh run needs a configuration")
        prepare_run_dir(config, run_dir, force)
        return config, run_dir, False
    if not (run_dir / CONFIG).exists():
        raise ConfigError("{run_dir|--resume}", str(run_dir), "holds no run (no config.toml)")
    found = inspect(run_dir, check_lock=False)
    if found.status in FINISHED:
        raise ConfigError(
            "{run_dir|--resume}", str(run_dir), f"holds a finished run (status {found.status})"
        )
    if found.status == "damaged":
        raise RunDirError(str(run_dir), found.note)
    config = load_config(run_dir / CONFIG)
    if found.resume is None:  # stopped before its first checkpoint: nothing to lose
        prepare_run_dir(config, run_dir, force=True, keep_log=True)
        _tell(run_dir, "no checkpoint yet: starting over from step 0")
        return config, run_dir, False
    config_path, deck_path = run_dir / CONFIG, run_dir / DECK
    if not deck_path.exists():
        raise RunDirError(str(run_dir), (
            "deck.lmp, the deck this run started with and a resume replays, is missing; "
            f"restore it with: {{lammps_heap.write_deck(lammps_heap.load_config('{config_path}'), "
            f"'{deck_path}')|lammps-heap deck {config_path} -o {deck_path}}} (the same package "
            "version renders the same deck), or "
            "start over with {force=True|--force}"
        ))  # fmt: skip
    for note in found.findings:
        _tell(run_dir, f"found: {note}")
    for checkpoint in found.skipped:
        aside = checkpoint.path.with_name(checkpoint.path.name + DAMAGED_SUFFIX)
        os.replace(checkpoint.path, aside)
        _tell(run_dir, f"{checkpoint.path.name} set aside as {aside.name}")
    if found.findings:
        _tell(run_dir, f"resuming from {found.resume.path.name} and its record")
    return config, run_dir, True


def _tell(run_dir: Path, text: str) -> None:
    """Say what a resume found or did: in run.log and in the log (a warning: whoever
    resumes should know)."""
    append_run_log(run_dir, text)
    logger.warning("%s: %s", run_dir, text)


def finish_run(
    run_dir: Path, document: dict[str, Any], monitor: list[dict[str, float]], *, write: bool
) -> RunSummary:
    """Close a run: a run that ended with data joins the blocks it wrote since a resume to
    those before it (:func:`~lammps_heap.rundir.checkpoints.merge_after_resume`); then
    monitor.csv, and summary.json: ``document``
    (:func:`~lammps_heap.rundir.summary.summary_document`) with the outputs now in the
    directory. ``write``: False on the MPI ranks but the first, which write nothing."""
    status = document["status"]
    if write:
        if status in FINISHED and status != "failed":
            merge_after_resume(run_dir)
        atomic_write_text(run_dir / MONITOR, monitor_text(monitor))
    document = {
        **document,
        "outputs": {k: name for k, name in OUTPUTS.items() if (run_dir / name).exists()},
    }
    if write:
        atomic_write_json(run_dir / SUMMARY, document)
    return RunSummary.from_dict(document, run_dir)
