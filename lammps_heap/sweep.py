"""Parameter sweeps: a grid of points, a hash-addressed store, Dask execution, results.

A sweep file (TOML) holds a ``[base]`` run configuration (the schema of ``run``), an
``[axes]`` table of dotted setting names -> lists of values (plus ``replicas = N``: N
seeds, seed = base seed + replica index) and optionally a ``[[points]]`` list of tables
of overrides. The points are the product of the ``[[points]]`` list (one empty point
when there is none), the ``[axes]`` grid and the replicas. Every point's configuration is
built and validated before anything runs.

Store (after signac): SWEEP_DIR/points/<hash>/ is the run directory of one point, the
hash being the first 12 hex digits of sha256 of the sorted JSON of its resolved
configuration (``SimulationConfig.to_dict()``); point.json holds its axis values and
SWEEP_DIR/index.json lists every point with its status. Each point runs in its own
``python -m lammps_heap run`` process, submitted as a task to a Dask cluster (a
LocalCluster on this machine's cores, or an existing scheduler), so a LAMMPS crash costs
one point. Afterwards every finished point is analysed and the results gathered into
results.csv / results.parquet, results_combined.csv (replicas combined) and
relations.csv (l_nu vs tan theta, lambda vs h per friction pair; Camenen & Richard).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import logging
import math
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from lammps_heap import rundir
from lammps_heap.children import die_with_parent
from lammps_heap.config import (
    ALTERNATIVE_KEYS,
    SECTIONS,
    SimulationConfig,
    config_from_dict,
    load_config,
    parse_override,
    read_toml,
    to_toml,
)
from lammps_heap.errors import ConfigError, LammpsHeapError, RunDirError, RunInProgress

logger = logging.getLogger(__name__)

REPLICAS = "replicas"
SWEEP_TABLES = ("base", "axes", "points")
POINTS_DIR = "points"
INDEX = "index.json"
POINT_JSON = "point.json"
CHILD_LOG = "sweep-run.log"  # the run process's stdout and stderr, appended per attempt
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
COMBINED_CSV = "results_combined.csv"
RELATIONS_CSV = "relations.csv"

QUANTITIES = ("phi0", "y0", "l_nu", "h", "lambda", "mu_s", "mu_2", "I0")
# Settings that every results row carries, whether swept or not.
PARAMETERS = (
    "protocol.theta", "material.mu_g", "material.mu_w", "geometry.gap", "protocol.seed",
)  # fmt: skip
THETA, SEED = "protocol.theta", "protocol.seed"
FINISHED_OK = ("done", "arrested", "not_steady")
STOP_GRACE_S = 300.0  # after Ctrl-C: how long running points get to checkpoint and stop
# A task that finds its point locked (a previous attempt whose worker died, checkpointing
# on its SIGTERM) waits this long for it, then leaves the point alone.
LOCK_WAIT_S = 300.0
POLL_S = 0.5
# Signals with which a run process is killed from outside (not a crash of its own).
KILLS = (signal.SIGKILL, signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


# ---------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class SweepPoint:
    """One parameter point: its axis values (dotted name -> value, in file order), its
    replica index, its validated configuration and its hashes.

    ``key`` = sha256(sorted JSON of config.to_dict())[:12] names its run directory;
    ``group`` is the same hash without the seed: the replicas of a point share it.
    """

    index: int
    values: tuple[tuple[str, Any], ...]
    replica: int
    config: SimulationConfig
    key: str
    group: str

    @property
    def values_dict(self) -> dict[str, Any]:
        return dict(self.values)

    @property
    def label(self) -> str:
        parts = [f"{k}={v}" for k, v in self.values]
        return " ".join([*parts, f"replica={self.replica}"])


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the names that vary (in order) and every point."""

    source: str
    axes: tuple[str, ...]
    replicas: int
    points: tuple[SweepPoint, ...]


def config_hash(config_dict: dict[str, Any]) -> str:
    """First 12 hex digits of sha256 of the sorted JSON of a configuration dict."""
    text = json.dumps(config_dict, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _group_hash(config: SimulationConfig) -> str:
    data = config.to_dict()
    data["protocol"].pop("seed")
    return config_hash(data)


def known_settings() -> list[str]:
    """Every dotted setting name a sweep may vary."""
    names = [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls)]
    return names + [f"{s}.{k}" for s, k in sorted(ALTERNATIVE_KEYS)]


def _check_setting(name: str, where: str, value: Any) -> None:
    known = known_settings()
    if name not in known:
        hint = difflib.get_close_matches(name, known, n=1)
        rule = "unknown setting" + (f" (did you mean {hint[0]}?)" if hint else "")
        raise ConfigError(f"{where}.{name}", value, rule)


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"protocol": {"theta": [..]}} and {"protocol.theta": [..]} -> {"protocol.theta": [..]}
    (TOML turns an unquoted dotted key into nested tables)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _apply(base: dict[str, Any], values: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """A copy of the TOML-shaped ``base`` with ``section.key`` values set. Setting
    grains.count drops grains.pile_height and vice versa (they are alternatives)."""
    data = copy.deepcopy(base)
    for name, value in values:
        section, _, key = name.partition(".")
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"base.{section}", table, "must be a table of settings")
        if section == "grains" and key in ("count", "pile_height"):
            table.pop("pile_height" if key == "count" else "count", None)
        table[key] = value
    return data


def _alternatives(name: str) -> set[str]:
    """A setting and those it replaces (grains.count and grains.pile_height)."""
    pair = {"grains.count", "grains.pile_height"}
    return pair if name in pair else {name}


def load_sweep(path: str | Path, overrides: Sequence[str] = ()) -> Sweep:
    """Read and validate a sweep file; ``overrides`` (``section.key=value``) apply to the
    base. Raises ConfigError naming the table, the point or the setting at fault."""
    return sweep_from_dict(read_toml(path, "SWEEP"), overrides, source=str(path))


def sweep_from_dict(
    data: dict[str, Any], overrides: Sequence[str] = (), source: str = "sweep"
) -> Sweep:
    """Expand and validate a sweep given as a TOML-shaped dict (see the module doc)."""
    for name in data:
        if name not in SWEEP_TABLES:
            hint = difflib.get_close_matches(name, SWEEP_TABLES, n=1)
            rule = "unknown table; a sweep file has [base], [axes] and [[points]]"
            raise ConfigError(name, "...", rule + (f" (did you mean {hint[0]}?)" if hint else ""))
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("base", base, "must be a table holding a run configuration")
    base = copy.deepcopy(base)

    axes_table = data.get("axes", {})
    if not isinstance(axes_table, dict):
        raise ConfigError("axes", axes_table, "must be a table of setting = [values]")
    axes_table = dict(axes_table)
    replicas = axes_table.pop(REPLICAS, 1)
    if isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 1:
        raise ConfigError("axes.replicas", replicas, "must be an integer >= 1 (seeds per point)")
    axes = _flatten(axes_table)
    for name, values in axes.items():
        _check_setting(name, "axes", values)
        if not isinstance(values, list) or not values:
            raise ConfigError(f"axes.{name}", values, "must be a non-empty list of values")

    explicit = data.get("points", [{}])
    if not isinstance(explicit, list) or not all(isinstance(p, dict) for p in explicit):
        raise ConfigError("points", explicit, "must be a list of tables ([[points]])")
    explicit = [_flatten(p) for p in explicit] or [{}]
    for n, point in enumerate(explicit, 1):
        for name, value in point.items():
            _check_setting(name, f"points[{n}]", value)
            if isinstance(value, list | dict):
                raise ConfigError(f"points[{n}].{name}", value, "must be a single value")
            if name in axes:
                raise ConfigError(
                    f"points[{n}].{name}", value, "is also an axis: set it in one place only"
                )
    if not axes and replicas == 1 and not any(explicit):
        raise ConfigError(
            "SWEEP", source, "has no [axes] and no [[points]]: nothing to sweep (one point "
            "is `lammps-heap run CONFIG`); add [axes] or [[points]]",
        )  # fmt: skip
    varied = {name for point in explicit for name in point} | set(axes)
    for text in overrides:
        section, key, value = parse_override(text)
        name = f"{section}.{key}"
        if _alternatives(name) & varied:
            raise ConfigError(
                "--set", text, f"{name} varies in the sweep (an axis or a [[points]] key), "
                "so --set would be overridden at every point: change it in the sweep file",
            )  # fmt: skip
        base = _apply(base, [(name, value)])

    names: list[str] = []
    for point in explicit:
        names += [k for k in point if k not in names]
    names += list(axes)
    combos = [
        [*point.items(), *zip(axes, grid, strict=True)]
        for point in explicit
        for grid in itertools.product(*axes.values())
    ]
    total = len(combos) * replicas
    points: list[SweepPoint] = []
    seen: dict[str, SweepPoint] = {}
    for values, replica in itertools.product(combos, range(replicas)):
        index = len(points)
        label = " ".join([*(f"{k}={v}" for k, v in values), f"replica={replica}"])
        try:
            merged = _apply(base, values)
            config = config_from_dict(merged)
            if replica:
                merged = _apply(merged, [(SEED, config.protocol.seed + replica)])
                config = config_from_dict(merged)
        except ConfigError as exc:
            raise ConfigError(
                exc.key, exc.value, f"{exc.rule} [sweep point {index + 1} of {total}: {label}]"
            ) from None
        key = config_hash(config.to_dict())
        point = SweepPoint(index, tuple(values), replica, config, key, _group_hash(config))
        if key in seen:
            raise ConfigError(
                "points", label,
                f"is the same configuration as sweep point {seen[key].index + 1} "
                f"({seen[key].label}): every point must differ",
            )  # fmt: skip
        seen[key] = point
        points.append(point)
    return Sweep(source=source, axes=tuple(names), replicas=replicas, points=tuple(points))


# ---------------------------------------------------------------------------- the store
def point_dir(out: Path, point: SweepPoint) -> Path:
    return Path(out) / POINTS_DIR / point.key


def _config_key(config: SimulationConfig) -> str:
    return json.dumps(config.to_dict(), sort_keys=True)


def adopt_older_points(sweep: Sweep, out: Path) -> dict[str, str]:
    """Give back their points to directories named by an older version's hash.

    A point's directory is named by the hash of its whole resolved configuration, so a
    setting added to the package (with a default that changes nothing) renames every
    point. A directory of the store whose config.toml, read by this version (new settings
    at their defaults), is exactly a point's configuration is that point: it is renamed
    to the point's hash (unless a live process holds it). A configuration that differs in
    any value (a changed default included) is not adopted: that point runs anew.
    Returns {old name: new name}.
    """
    points = Path(out) / POINTS_DIR
    if not points.is_dir():
        return {}
    keys = {p.key for p in sweep.points}
    wanted = {_config_key(p.config): p.key for p in sweep.points if not (points / p.key).exists()}
    if not wanted:
        return {}
    moved = {}
    for path in sorted(points.iterdir()):
        if path.name in keys or not (path / rundir.CONFIG).exists():
            continue
        try:
            key = wanted.get(_config_key(load_config(path / rundir.CONFIG)))
        except LammpsHeapError:
            continue
        if key is None or (points / key).exists() or rundir.is_locked(path):
            continue
        path.rename(points / key)
        moved[path.name] = key
        logger.info("point %s adopted as %s (same configuration, older hash)", path.name, key)
    return moved


def stored(run_dir: Path) -> rundir.Found:
    """What a point's run directory holds (:func:`rundir.inspect`; checkpoints checked by
    size: the run process checks their sha256 when it resumes)."""
    return rundir.inspect(run_dir, verify=False)


def stored_status(run_dir: Path) -> str:
    """A point's status from its run directory: ``running`` (locked by a live process),
    a finished status from summary.json, ``interrupted`` (stopped or killed after it
    started: resumable), ``damaged`` (cannot go on without starting over) or ``pending``."""
    return stored(run_dir).status


def prepare_store(sweep: Sweep, out: Path) -> None:
    """Make every point's directory: point.json (axis values) and, for a point not run
    yet, its configuration (config.toml, which the engine rewrites with versions). A
    point that a live process is running is left alone."""
    for point in sweep.points:
        path = point_dir(out, point)
        path.mkdir(parents=True, exist_ok=True)
        if rundir.is_locked(path):
            continue
        doc = {
            "hash": point.key,
            "group": point.group,
            "values": point.values_dict,
            "replica": point.replica,
            "seed": point.config.protocol.seed,
            "sweep": sweep.source,
        }
        if rundir.read_json(path / POINT_JSON) != doc:
            rundir.atomic_write_json(path / POINT_JSON, doc)
        if not (path / rundir.CONFIG).exists():
            rundir.atomic_write_text(path / rundir.CONFIG, to_toml(point.config))


def write_index(sweep: Sweep, out: Path, status: dict[str, str], notes: dict[str, str]) -> None:
    """SWEEP_DIR/index.json: every point with its hash, axis values and status."""
    counts: dict[str, int] = {}
    for point in sweep.points:
        counts[status[point.key]] = counts.get(status[point.key], 0) + 1
    doc = {
        "sweep": sweep.source,
        "axes": list(sweep.axes),
        "replicas": sweep.replicas,
        "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "counts": counts,
        "points": [
            {
                "hash": p.key,
                "group": p.group,
                "index": p.index,
                "values": p.values_dict,
                "replica": p.replica,
                "status": status[p.key],
                "message": notes.get(p.key, ""),
                "dir": f"{POINTS_DIR}/{p.key}",
            }
            for p in sweep.points
        ],
    }
    rundir.atomic_write_json(Path(out) / INDEX, doc)


def read_index(out: Path) -> dict[str, Any]:
    """SWEEP_DIR/index.json; ConfigError when it is missing or damaged."""
    path = Path(out) / INDEX
    doc = rundir.read_json(path)
    if doc is None and path.exists():
        raise ConfigError("SWEEP_DIR", str(out), "its index.json is damaged (run the sweep again "
                          "to rewrite it)")  # fmt: skip
    if doc is None or not isinstance(doc.get("axes", []), list):
        raise ConfigError("SWEEP_DIR", str(out), "holds no index.json (not a sweep directory)")
    return doc


def check_stored_results(out: Path) -> None:
    """Check that a sweep directory's results.csv can be drawn from (``plot``): it reads
    as CSV with a row per point and the hash, status, dir and parameter columns, the
    parameters numbers. ConfigError / RunDirError saying what is wrong otherwise."""
    import pandas as pd

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError("SWEEP_DIR", str(out), "is not a directory")
    axes = read_index(out).get("axes", [])
    path = out / RESULTS_CSV
    if not path.exists():
        raise ConfigError("SWEEP_DIR", str(out), "holds no results.csv (run the sweep first)")
    fix = "run the sweep again to rewrite it"
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise RunDirError(str(out), f"results.csv cannot be read ({exc}); {fix}") from None
    needed = ["hash", "group", "replica", "status", "dir", *parameter_columns(axes)]
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise RunDirError(str(out), f"results.csv lacks the columns {', '.join(missing)}; {fix}")
    if table.empty:
        raise RunDirError(str(out), f"results.csv has no rows; {fix}")
    for name in [*parameter_columns(axes), "replica", *QUANTITIES]:
        if name in table and pd.to_numeric(table[name], errors="coerce").isna().gt(
                table[name].isna()).any():  # fmt: skip
            raise RunDirError(str(out), f"results.csv: column {name} holds non-numbers; {fix}")


@dataclass(frozen=True)
class Job:
    """A point to run: ``resume`` continues its checkpoint, else a fresh run (as planned;
    the task decides again when it starts, from what the directory holds then)."""

    point: SweepPoint
    run_dir: Path
    resume: bool
    retry_failed: bool = False

    def command(self) -> list[str]:
        return _command(self.run_dir, resume=self.resume, force=self.retry_failed)


def _command(run_dir: Path, resume: bool, force: bool, ranks: int = 1) -> list[str]:
    if resume:
        argv = ["run", "--resume", str(run_dir)]
    else:
        argv = ["run", str(run_dir / rundir.CONFIG), "--out", str(run_dir)]
        argv += ["--force"] if force else []
    argv += ["--ranks", str(ranks)] if ranks > 1 else []
    return [sys.executable, "-m", "lammps_heap", *argv, "--quiet"]


def _killed_with_checkpoint(run_dir: Path) -> bool:
    """A failed point that was killed or crashed (no LAMMPS error) and holds a checkpoint
    it can resume from: a retry resumes it rather than start it over."""
    summary = rundir.read_json(run_dir / rundir.SUMMARY) or {}
    if summary.get("status") != "failed" or summary.get("lammps_message"):
        return False
    if rundir.finished_evidence(run_dir):  # the engine itself ended it: not a kill
        return False
    checkpoints, _ = rundir.read_checkpoints(run_dir, verify=False)
    return any(not cp.problem for cp in checkpoints)


def plan_jobs(
    sweep: Sweep, out: Path, retry_failed: bool, notes: dict[str, str] | None = None
) -> tuple[list[Job], dict[str, str]]:
    """Which points to run: finished ones (done/arrested/not_steady) are skipped,
    interrupted ones resumed, pending ones started; failed and damaged ones only with
    ``retry_failed``: from their checkpoint when the process was killed, else from
    scratch. A point a live process holds (``running``) is left alone. Returns the jobs
    and every point's stored status; ``notes`` gets what was found where it matters."""
    jobs, status = [], {}
    for point in sweep.points:
        path = point_dir(out, point)
        found = stored(path)
        status[point.key] = found.status
        if notes is not None and found.status in ("running", "damaged"):
            notes[point.key] = found.note
        if found.status in FINISHED_OK or found.status == "running":
            continue
        if found.status in ("failed", "damaged") and not retry_failed:
            continue
        resume = found.status == "interrupted" or _killed_with_checkpoint(path)
        jobs.append(Job(point, path, resume=resume, retry_failed=retry_failed))
    return jobs, status


def point_command(run_dir: Path, retry_failed: bool, ranks: int = 1) -> list[str] | None:
    """The run command for a point, decided from what its directory holds now (in the
    task, so that a task rescheduled after its worker died resumes what the first attempt
    checkpointed): None when there is nothing to run."""
    found = rundir.inspect(run_dir, check_lock=False, verify=False)
    if found.status in FINISHED_OK or found.status == "running":
        return None
    if found.status in ("failed", "damaged"):
        if not retry_failed:
            return None
        if _killed_with_checkpoint(run_dir):
            return _command(run_dir, resume=True, force=False, ranks=ranks)
        return _command(run_dir, resume=False, force=True, ranks=ranks)
    return _command(run_dir, resume=found.status == "interrupted", force=False, ranks=ranks)


def _retry_from_checkpoint(run_dir: Path) -> None:
    """A killed point retried from its checkpoint: its failure summary is kept as
    summary.failed.json (``run --resume`` refuses a directory whose summary is final)."""
    with rundir.locked(run_dir, create=False):
        if _killed_with_checkpoint(run_dir):
            os.replace(run_dir / rundir.SUMMARY, run_dir / "summary.failed.json")


# ---------------------------------------------------------------------------- a point's task
# In each worker process: the run processes it started (key -> Popen) and the sweeps told
# to stop, so that a stop request reaches the running points and no new one starts.
_CHILDREN: dict[str, subprocess.Popen] = {}
_ACTIVE: set[str] = set()  # points whose task is running (the run, then its analysis)
_STOPPING: set[str] = set()
_LOCK = threading.Lock()


def run_point_task(
    run_dir: str, key: str, sweep_id: str, retry_failed: bool, ranks: int = 1
) -> dict:
    """The Dask task of a point: wait for its directory to be free (a previous attempt
    whose worker died checkpoints on the SIGTERM it got), decide what to run from what
    the directory holds, and run it (:func:`run_point_process`). A point still locked
    after LOCK_WAIT_S is left alone (``running``)."""
    path = Path(run_dir)
    deadline = time.monotonic() + LOCK_WAIT_S
    while rundir.is_locked(path):
        with _LOCK:
            if sweep_id in _STOPPING:
                return {"key": key, "status": "not_started", "message": "the sweep was stopped"}
        if time.monotonic() > deadline:
            found = rundir.inspect(path, verify=False)
            return {"key": key, "status": found.status, "message": found.note}
        time.sleep(min(POLL_S, LOCK_WAIT_S))
    command = point_command(path, retry_failed, ranks)
    if command is None:
        found = rundir.inspect(path, verify=False)
        return {"key": key, "status": found.status, "message": found.note}
    if "--resume" in command and (path / rundir.SUMMARY).exists():
        try:
            _retry_from_checkpoint(path)
        except RunInProgress as exc:
            return {"key": key, "status": "running", "message": str(exc)}
    return run_point_process(command, run_dir, key, sweep_id)


def _identity(path: Path) -> tuple[int, int, int] | None:
    """Which file is at ``path`` (inode, mtime, size): a rewritten summary is a new one."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def run_point_process(command: list[str], run_dir: str, key: str, sweep_id: str) -> dict:
    """Run one point's command in its own process and return its status.

    The process is in its own process group and dies with the thread that started it
    (SIGTERM, :func:`children.die_with_parent`): a worker killed hard takes its point
    down with it, checkpointed. A finished point is analysed here too (analysis.json,
    profiles.csv). The process's output is appended to RUN_DIR/sweep-run.log. Nothing
    in the directory is removed: a process that ends without writing a new summary.json
    gets one written here (``interrupted`` when it was killed from outside and can go on,
    else ``failed``), unless a live process holds the directory (``running``: refused,
    left alone).
    """
    path = Path(run_dir)
    started = time.monotonic()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with _LOCK:
        if sweep_id in _STOPPING:
            return {"key": key, "status": "not_started", "message": "the sweep was stopped"}
        _ACTIVE.add(key)
        before = _identity(path / rundir.SUMMARY)
        log = open(path / CHILD_LOG, "a")  # noqa: SIM115 - closed below, after the process
        log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} {shlex.join(command)}\n")
        log.flush()
        try:
            proc = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=env, process_group=0, preexec_fn=die_with_parent(signal.SIGTERM),
            )  # fmt: skip
        except OSError:
            log.close()
            _ACTIVE.discard(key)
            raise
        _CHILDREN[key] = proc
    try:
        code = proc.wait()
        log.close()
        with _LOCK:
            _CHILDREN.pop(key, None)
        fresh = _identity(path / rundir.SUMMARY) != before
        summary = rundir.read_json(path / rundir.SUMMARY) if fresh else None
        if summary is None and rundir.is_locked(path):
            summary = {"status": "running", "message": str(RunInProgress(
                str(path), rundir.lock_holder(path))) + ": left alone"}  # fmt: skip
        elif summary is None:
            summary = _crash_summary(path, code)
        if summary["status"] == "interrupted" and -code != signal.SIGKILL:
            # stopped from outside (SIGINT or SIGTERM sent to it): start no more points;
            # one killed outright (the OOM killer) costs that point only
            with _LOCK:
                _STOPPING.add(sweep_id)
        elif summary["status"] in FINISHED_OK:
            try:  # analyse where it ran, in parallel; gather_results reuses analysis.json
                analyse_point(path)
            except Exception as exc:  # gather_results tries again and reports
                print(f"analysis of {path} failed: {exc!r}", file=sys.stderr)
    finally:
        log.close()
        with _LOCK:
            _CHILDREN.pop(key, None)
            _ACTIVE.discard(key)
    return {
        "key": key,
        "status": summary["status"],
        "message": summary.get("message", ""),
        "lammps_message": summary.get("lammps_message", ""),
        "returncode": code,
        "wall_time_s": time.monotonic() - started,
    }


def _crash_summary(path: Path, code: int) -> dict[str, Any]:
    """summary.json for a run process that ended without writing one: ``interrupted``
    when it was killed from outside (SIGKILL, SIGTERM, SIGINT, SIGHUP) and can go on
    (from its newest checkpoint, or from step 0 with nothing to lose), else ``failed``."""
    found = rundir.inspect(path, check_lock=False, verify=False)
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        message = f"the run process was killed by {name}"
        if -code in KILLS and found.status in ("interrupted", "pending"):
            where = f"{found.resume.path.name}" if found.resume else "step 0 (no checkpoint yet)"
            summary = {"status": "interrupted", "message": f"{message}; it resumes from {where}",
                       "lammps_message": "", "returncode": code}  # fmt: skip
            rundir.atomic_write_json(path / rundir.SUMMARY, summary)
            return summary
    elif code == 130:
        return {"status": "interrupted", "message": "interrupted before the run started"}
    else:
        message = f"the run process exited with status {code} without a summary"
    tail = (path / CHILD_LOG).read_text(errors="replace").splitlines()[-5:]
    errors = [line for line in tail if "ERROR" in line or "error" in line]
    summary = {
        "status": "failed",
        "message": message + (f": {errors[-1].strip()}" if errors else ""),
        "lammps_message": errors[-1].strip() if errors else "",
        "returncode": code,
    }
    rundir.atomic_write_json(path / rundir.SUMMARY, summary)
    return summary


def running_points() -> list[str]:
    """In a worker: the keys of the points being run or analysed."""
    with _LOCK:
        return sorted(_ACTIVE)


def stop_children(sweep_id: str) -> int:
    """In a worker: start no more points of this sweep; SIGTERM the running ones (the
    engine checkpoints and stops at the next block). Returns how many were signalled."""
    with _LOCK:
        _STOPPING.add(sweep_id)
        procs = list(_CHILDREN.values())
    for proc in procs:
        if proc.poll() is None:
            try:  # the point's whole process group (its own, see run_point_process)
                os.killpg(proc.pid, signal.SIGTERM)
            except OSError:
                proc.send_signal(signal.SIGTERM)
    return len(procs)


# ---------------------------------------------------------------------------- execution
@dataclass(frozen=True)
class SweepReport:
    """How a sweep invocation ended: every point's status and what was run."""

    out: Path
    status: dict[str, str]
    ran: int
    interrupted: bool
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for s in self.status.values():
            out[s] = out.get(s, 0) + 1
        return out

    @property
    def exit_code(self) -> int:
        """0 every point finished (done/arrested/not_steady); 1 any failed or damaged;
        130 stopped, or a point left to another process (resumable)."""
        if self.interrupted:
            return 130
        if any(s in ("failed", "damaged") for s in self.status.values()):
            return 1
        if all(s in FINISHED_OK for s in self.status.values()):
            return 0
        return 130  # some point was stopped from outside: resumable


class _Interrupt:
    """SIGTERM -> KeyboardInterrupt in the main thread, so both stop a sweep cleanly."""

    def __enter__(self) -> _Interrupt:
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)


def check_scheduler_address(address: str) -> None:
    """A Dask scheduler address: SCHEME://HOST:PORT with a network scheme (tcp, tls, ...)."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import backends

    rule = "is not a Dask scheduler address: give tcp://HOST:PORT (e.g. tcp://node001:8786)"
    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        raise ConfigError("--scheduler", address, rule) from None
    if scheme not in backends or scheme == "inproc" or not host or any(c.isspace() for c in host):
        raise ConfigError("--scheduler", address, rule)
    if not 0 < int(port) < 65536:
        raise ConfigError("--scheduler", address, "its port must lie in [1, 65535]")


def _start_client(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    """A Dask client: to ``scheduler`` when given, else to a LocalCluster of ``workers``
    single-threaded worker processes (whose SIGINT is ignored: Ctrl-C is handled here)."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a declared dependency
        raise LammpsHeapError(
            "sweeps need dask.distributed: pip install 'dask[distributed]'"
        ) from None
    if scheduler:
        check_scheduler_address(scheduler)
        try:
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError("--scheduler", scheduler, f"cannot reach it ({exc})") from None
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    # Workers spawned now inherit SIG_IGN: a Ctrl-C does not kill them mid-task. A
    # saturation of 1 keeps queued points on the scheduler, not behind a long point.
    try:
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
            )  # fmt: skip
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


class _Progress:
    """An overall bar (tqdm on stderr when it is a terminal) or one line per point."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.quiet, self.total, self.finished = quiet, total, 0
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="sweep", unit="point", file=sys.stderr,
                            dynamic_ncols=True)  # fmt: skip

    def update(self, running: int, failed: int, job: Job | None = None, result=None) -> None:
        if job is not None:
            self.finished += 1
        if self.bar is not None:
            if job is not None:
                self.bar.update(1)
            self.bar.set_postfix_str(f"running={running} failed={failed}")
        elif job is not None and not self.quiet:
            print(
                f"lammps-heap: [{self.finished}/{self.total}] {job.point.key} "
                f"({job.point.label}): {result['status']} {result.get('message', '')}".rstrip(),
                file=sys.stderr,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def execute_jobs(
    sweep: Sweep,
    out: Path,
    jobs: list[Job],
    status: dict[str, str],
    *,
    workers: int,
    scheduler: str | None = None,
    quiet: bool = False,
    notes: dict[str, str] | None = None,
    ranks: int = 1,
) -> tuple[dict[str, str], dict[str, str], bool]:
    """Run the jobs as Dask tasks; keep index.json current. Returns (status, messages,
    interrupted?). Ctrl-C (or SIGTERM) asks every running point to checkpoint and stop,
    waits for them, and closes the cluster; every point stays resumable."""
    status, notes = dict(status), dict(notes or {})
    sweep_id = uuid.uuid4().hex
    client, cluster = _start_client(min(workers, len(jobs)), scheduler)
    progress = _Progress(len(jobs), quiet)
    futures: dict[Any, Job] = {}
    lost: set[str] = set()  # points whose task died with its workers: the directory says
    interrupted = False
    try:
        for job in jobs:
            status[job.point.key] = "queued"
            future = client.submit(
                run_point_task, str(job.run_dir), job.point.key, sweep_id, job.retry_failed,
                ranks, key=f"lammps-heap-{job.point.key}-{sweep_id[:8]}", pure=False,
                retries=0,
            )  # fmt: skip
            futures[future] = job
        write_index(sweep, out, status, notes)
        pending = set(futures)
        running_keys: set[str] = set()
        last_poll = 0.0
        while pending:
            time.sleep(POLL_S)
            changed = False
            for future in [f for f in pending if f.done()]:
                pending.discard(future)
                job = futures[future]
                result = _result(future, job)
                if result.get("task_failed"):
                    lost.add(job.point.key)
                status[job.point.key] = result["status"]
                notes[job.point.key] = result.get("lammps_message") or result.get("message", "")
                failed = sum(status[j.point.key] == "failed" for j in jobs)
                progress.update(len(running_keys), failed, job, result)
                changed = True
            if time.monotonic() - last_poll > 2 * POLL_S:
                last_poll = time.monotonic()
                running_keys = _running(client, futures, pending)
                for future in pending:
                    key = futures[future].point.key
                    new = "running" if key in running_keys else "queued"
                    changed |= status[key] != new
                    status[key] = new
                failed = sum(status[j.point.key] == "failed" for j in jobs)
                progress.update(len(running_keys), failed)
            if changed:
                write_index(sweep, out, status, notes)
    except KeyboardInterrupt:
        interrupted = True
        progress.close()
        print("lammps-heap: stopping: running points checkpoint and stop "
              "(Ctrl-C again to leave at once)", file=sys.stderr)  # fmt: skip
        _stop(client, sweep_id, list(futures))
    finally:
        progress.close()
        _close(client, cluster)
    for job in jobs:  # the run directories are the truth once the tasks are over
        key = job.point.key
        if status[key] in ("queued", "running", "not_started") or interrupted or key in lost:
            found = stored(job.run_dir)
            status[key] = found.status
            if found.note and found.status in ("running", "damaged"):
                notes[key] = found.note
    write_index(sweep, out, status, notes)
    return status, notes, interrupted


def _result(future: Any, job: Job) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as exc:  # the task itself failed (a worker died): the point did not
        return {"key": job.point.key, "status": "failed", "message": f"task failed: {exc}",
                "task_failed": True}  # fmt: skip


def _running(client: Any, futures: dict[Any, Job], pending: set) -> set[str]:
    """The points being run (or analysed) on some worker right now."""
    try:
        per_worker = client.run(running_points)
    except Exception:  # a worker is busy starting or gone: report nothing this time
        return set()
    live = {key for keys in per_worker.values() for key in keys}
    return {futures[f].point.key for f in pending if futures[f].point.key in live}


def _stop(client: Any, sweep_id: str, futures: list) -> None:
    """Tell every worker to stop this sweep; wait for the running points to stop."""
    from dask.distributed import wait

    try:
        client.run(stop_children, sweep_id)
        wait(futures, timeout=STOP_GRACE_S)
    except KeyboardInterrupt:
        print("lammps-heap: leaving now; the running points were told to stop",
              file=sys.stderr)  # fmt: skip
    except Exception as exc:  # a timeout, or workers already gone
        print(f"lammps-heap: while stopping: {exc!r}", file=sys.stderr)


def _close(client: Any, cluster: Any) -> None:
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    except Exception:  # pragma: no cover - best effort at shutdown
        pass


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    quiet: bool = False,
    results: bool = True,
    figures: bool = True,
    ranks: int = 1,
) -> SweepReport:
    """Run every point of ``sweep`` not finished yet into ``out`` (each on ``ranks`` MPI
    ranks); then analyse every finished point, gather the results and draw the figures."""
    out = Path(out).resolve()  # the run processes get absolute run directories
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise ConfigError("--workers", workers, "must be >= 1")
    if ranks < 1:
        raise ConfigError("--ranks", ranks, "must be >= 1")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("--out", str(out), f"cannot be made: {exc.strerror}") from None
    adopted = adopt_older_points(sweep, out)
    if adopted and not quiet:
        print(f"lammps-heap: sweep: {len(adopted)} point directories of an older version "
              "renamed to their hash (same configuration)", file=sys.stderr)  # fmt: skip
    prepare_store(sweep, out)
    notes: dict[str, str] = {}
    jobs, status = plan_jobs(sweep, out, retry_failed, notes)
    write_index(sweep, out, status, notes)
    interrupted = False
    if jobs:
        if not quiet:
            skipped = len(sweep.points) - len(jobs)
            print(f"lammps-heap: sweep {sweep.source}: {len(sweep.points)} points, {len(jobs)} "
                  f"to run, {skipped} finished already; into {out}", file=sys.stderr)  # fmt: skip
        with _Interrupt():
            status, notes, interrupted = execute_jobs(
                sweep, out, jobs, status, workers=workers, scheduler=scheduler, quiet=quiet,
                notes=notes, ranks=ranks,
            )  # fmt: skip
    messages: list[str] = []
    if not interrupted and results:
        gather_results(sweep, out, quiet=quiet)
        if figures:
            from lammps_heap import plots

            _, notes_ = plots.plot_sweep(out)
            messages += notes_
    return SweepReport(out, status, len(jobs), interrupted, tuple(messages))


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class ReplicaMean:
    """The mean of a quantity over replicas, its standard error and how many entered."""

    value: float
    stderr: float
    n: int


def combine_replicas(values: Sequence[float], stderrs: Sequence[float]) -> ReplicaMean:
    """Mean over replicas x_bar = sum(x_i)/n, with standard error
    max(sqrt(sum(se_i^2))/n, s/sqrt(n)), s the sample standard deviation of the x_i: the
    propagated error, or the scatter between replicas when that is larger. Replicas
    without a value are left out; an unknown se_i leaves the scatter alone; n = 1 keeps
    its own error."""
    x = np.asarray(values, dtype=float)
    se = np.asarray(stderrs, dtype=float)
    keep = np.isfinite(x)
    x, se = x[keep], se[keep]
    n = len(x)
    if n == 0:
        return ReplicaMean(math.nan, math.nan, 0)
    mean = float(x.mean())
    propagated = float(np.sqrt(np.sum(se**2)) / n) if np.all(np.isfinite(se)) else math.nan
    spread = float(x.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return ReplicaMean(mean, float(np.fmax(propagated, spread)), n)


def parameter_columns(axes: Sequence[str]) -> list[str]:
    """The parameter columns of results.csv: the standard ones, then any other axis."""
    return [*PARAMETERS, *(a for a in axes if a not in PARAMETERS)]


def _parameter_value(point: SweepPoint, name: str) -> Any:
    section, _, key = name.partition(".")
    obj = getattr(point.config, section, None)
    if obj is not None and hasattr(obj, key):
        return getattr(obj, key)
    return point.values_dict.get(name)


def analyse_point(run_dir: Path) -> tuple[dict[str, Any] | None, str]:
    """analysis.json of a finished point (computed and written when missing or older
    than summary.json), or None with the reason."""
    from lammps_heap import analysis as an

    path = run_dir / an.ANALYSIS
    summary = run_dir / rundir.SUMMARY
    if (
        path.exists()
        and (run_dir / an.PROFILES_CSV).exists()
        and (not summary.exists() or path.stat().st_mtime >= summary.stat().st_mtime)
    ):
        doc = rundir.read_json(path)
        if doc is not None:
            return doc, ""
    try:
        result = an.analyze_run_dir(run_dir)
    except (LammpsHeapError, ValueError, KeyError) as exc:
        return None, f"analysis failed: {exc}"
    an.write_analysis(result, run_dir)
    return result.to_dict(), ""


def _fit_reasons(doc: dict[str, Any]) -> str:
    by_reason: dict[str, list[str]] = {}
    for q in QUANTITIES:
        entry = doc.get(q) or {}
        if entry.get("value") is None:
            by_reason.setdefault(entry.get("reason") or "no value", []).append(q)
    return "; ".join(f"{', '.join(qs)}: {reason}" for reason, qs in by_reason.items())


def results_table(sweep: Sweep, out: Path, quiet: bool = True):
    """One row per point: hash, group, status, parameters, each quantity with its
    standard error (``q``, ``q_err``; NaN where the fit failed) and a ``reason``."""
    import pandas as pd

    params = parameter_columns(sweep.axes)
    rows = []
    for point in sweep.points:
        path = point_dir(out, point)
        status = stored_status(path)
        row: dict[str, Any] = {"hash": point.key, "group": point.group, "index": point.index,
                               "replica": point.replica}  # fmt: skip
        row.update({name: _parameter_value(point, name) for name in params})
        row["status"] = status
        doc, reason = None, ""
        if status in FINISHED_OK:
            doc, reason = analyse_point(path)
        elif status == "failed":
            summary = rundir.read_json(path / rundir.SUMMARY) or {}
            reason = f"run failed: {summary.get('lammps_message') or summary.get('message', '')}"
        elif status in ("damaged", "running"):
            reason = f"{status}: {stored(path).note}"
        else:
            reason = f"not finished (status {status})"
        for q in QUANTITIES:
            entry = (doc or {}).get(q) or {}
            value, err = entry.get("value"), entry.get("stderr")
            row[q] = math.nan if value is None else float(value)
            row[f"{q}_err"] = math.nan if err is None else float(err)
        row["reason"] = _fit_reasons(doc) if doc is not None else reason
        row["dir"] = f"{POINTS_DIR}/{point.key}"
        rows.append(row)
        if not quiet and doc is None and status in FINISHED_OK:
            print(f"lammps-heap: {point.key}: {reason}", file=sys.stderr)
    return pd.DataFrame(rows)


def _status_of(statuses: Sequence[str]) -> str:
    unique = sorted(set(statuses))
    return unique[0] if len(unique) == 1 else "mixed(" + ",".join(unique) + ")"


def combined_table(results, axes: Sequence[str]):
    """The replicas of each point (same parameters but the seed) combined with
    :func:`combine_replicas`: one row per group."""
    import pandas as pd

    params = [c for c in parameter_columns(axes) if c != SEED]
    rows = []
    for group, part in results.groupby("group", sort=False):
        ok = part[part["status"].isin(FINISHED_OK)]
        row: dict[str, Any] = {"group": group}
        row.update({c: part.iloc[0][c] for c in params})
        row["n_replicas"] = len(part)
        row["n_finished"] = len(ok)
        row["status"] = _status_of(list(part["status"]))
        for q in QUANTITIES:
            mean = combine_replicas(ok[q].to_numpy(), ok[f"{q}_err"].to_numpy())
            row[q], row[f"{q}_err"], row[f"{q}_n"] = mean.value, mean.stderr, mean.n
        reasons = sorted({r for r in part["reason"] if r})
        row["reason"] = " | ".join(reasons)
        rows.append(row)
    return pd.DataFrame(rows)


RELATIONS = (
    ("l_nu_vs_tan_theta", "tan_theta", "l_nu"),  # l_nu = slope tan(theta) + intercept
    ("lambda_vs_h", "h", "lambda"),  # lambda = slope h + intercept (Camenen & Richard)
)


def relation_groups(table, axes: Sequence[str]) -> Iterator[tuple[dict[str, Any], Any]]:
    """(parameters, rows) for each set of parameters other than theta and the seed: the
    friction pair (mu_g, mu_w), the gap and any other axis."""
    keys = [c for c in parameter_columns(axes) if c not in (THETA, SEED)]
    for values, part in table.groupby(keys, sort=True, dropna=False):
        yield dict(zip(keys, values, strict=True)), part


def relations_table(combined, axes: Sequence[str]):
    """Straight-line fits across angles (fits.fit_line, weighted by the errors of y):
    l_nu vs tan(theta) and lambda vs h, per friction pair; only points whose replicas are
    all ``done``. A relation that cannot be fitted gets NaN and a reason."""
    import pandas as pd

    from lammps_heap import fits

    rows = []
    for params, part in relation_groups(combined, axes):
        flowing = part[part["status"] == "done"].copy()
        flowing["tan_theta"] = np.tan(np.radians(flowing[THETA].astype(float)))
        for name, xcol, ycol in RELATIONS:
            sel = flowing[np.isfinite(flowing[xcol]) & np.isfinite(flowing[ycol])]
            err = sel[f"{ycol}_err"].to_numpy(dtype=float)
            err = err if len(err) and np.all(np.isfinite(err) & (err > 0)) else None
            row: dict[str, Any] = {"relation": name, **params, "n_points": len(sel)}
            result = fits.fit_line(sel[xcol].to_numpy(float), sel[ycol].to_numpy(float), err)
            for p in ("slope", "intercept"):
                est = result.params.get(p) if result.ok else None
                row[p] = est.value if est else math.nan
                row[f"{p}_err"] = est.stderr if est else math.nan
            row["chi2_reduced"] = result.chi2_reduced if result.ok else math.nan
            row["x_min"] = float(sel[xcol].min()) if len(sel) else math.nan
            row["x_max"] = float(sel[xcol].max()) if len(sel) else math.nan
            reason = "" if result.ok else result.reason
            if not result.ok and len(sel) < len(part):
                reason += f" ({len(part) - len(sel)} of {len(part)} points without both values"
                reason += " or not all replicas done)"
            row["reason"] = reason
            rows.append(row)
    return pd.DataFrame(rows)


def gather_results(sweep: Sweep, out: str | Path, quiet: bool = True) -> dict[str, Path]:
    """Analyse the finished points and write results.csv / .parquet,
    results_combined.csv and relations.csv into ``out``."""
    out = Path(out)
    adopt_older_points(sweep, out)
    table = results_table(sweep, out, quiet=quiet)
    combined = combined_table(table, sweep.axes)
    relations = relations_table(combined, sweep.axes)
    paths = {
        "results": out / RESULTS_CSV,
        "parquet": out / RESULTS_PARQUET,
        "combined": out / COMBINED_CSV,
        "relations": out / RELATIONS_CSV,
    }
    rundir.atomic_write_text(paths["results"], table.to_csv(index=False))
    tmp = paths["parquet"].with_name(f".{RESULTS_PARQUET}.tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, paths["parquet"])
    rundir.atomic_write_text(paths["combined"], combined.to_csv(index=False))
    rundir.atomic_write_text(paths["relations"], relations.to_csv(index=False))
    return paths
