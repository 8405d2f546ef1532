"""How a run ended: RUN_DIR/summary.json, written from :func:`summary_document` and read
back as :class:`RunSummary`.

The engine gives what it knows at the end of a run to :func:`summary_document`
(lammps_heap.rundir.lifecycle.finish_run writes it; docs, "The run directory");
:class:`RunSummary` reads it back with typed fields (status, steps, the averaging window,
timings, paths of the outputs) and gives the document itself with
:meth:`RunSummary.to_dict`. Reading ``summary["status"]`` as a mapping still works, for
code written when runs returned the JSON document.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lammps_heap._version import __version__
from lammps_heap.config import Protocol
from lammps_heap.errors import RunDirError
from lammps_heap.rundir.checkpoints import Progress
from lammps_heap.rundir.files import SUMMARY, read_json

# Exit status of ``lammps-heap run`` per run status (docs, "Commands").
EXIT_STATUS = {
    "done": 0, "failed": 1, "arrested": 3, "not_steady": 3, "interrupted": 130, "settled": 0,
}  # fmt: skip


@dataclass(frozen=True)
class Steps:
    """Where the run got to, in steps: the last step, the tilt, the averaging window
    (first, last] (None without one: arrested, not steady, failed, interrupted)."""

    final: int
    tilt: int | None
    averaging_window: tuple[int, int] | None
    stopped_at_target_precision: bool
    block_steps: int
    timestep: float

    @property
    def window_time(self) -> float:
        """Length of the averaging window in sqrt(d/g) (NaN without one)."""
        if self.averaging_window is None:
            return math.nan
        return (self.averaging_window[1] - self.averaging_window[0]) * self.timestep


@dataclass(frozen=True)
class StageTiming:
    """One stage's wall time (s), steps and steps per second, and the CPU time (s) of the
    run process over it (every thread; rank 0's only on MPI ranks; nan in older runs)."""

    wall_time_s: float
    steps: int
    steps_per_s: float
    cpu_time_s: float = math.nan


@dataclass(frozen=True)
class Timings:
    """Wall time of the run (s), its mean steps per second, each stage's timing, and the
    CPU time (s) of the run process (as :class:`StageTiming`'s)."""

    wall_time_s: float
    steps_per_s: float
    stages: dict[str, StageTiming] = field(default_factory=dict)
    cpu_time_s: float = math.nan


@dataclass(frozen=True)
class SteadyVerdict:
    """The steady-state verdict as summary.json records it (its ``steady`` section):
    ``steady`` (start_step where the stationary part begins), ``arrested`` or
    ``not_yet``; rms_speed in sqrt(gd)."""

    status: str
    start_step: int | None
    rms_speed: float
    reason: str


@dataclass(frozen=True)
class RunSummary(Mapping[str, Any]):
    """A run's outcome (RUN_DIR/summary.json).

    status: ``done``, ``arrested``, ``not_steady``, ``failed``, ``interrupted`` or ``settled``;
    message: what happened, in words; lammps_message: LAMMPS's ERROR line of a failed run.
    steps, timings, steady: typed views of their sections (None where the run never got
    there: a run process killed before it wrote them). bed, walls: the glued bed's coverage
    and the mean number of grains on each sidewall, as written. outputs: each output file's
    path, by role (``profiles``, ``dump``, ``monitor``, ...). And settled_in, the shared
    pile the run started from (``piles/<key>`` of its sweep; the pile's own run ends
    ``settled``, lammps_heap.rundir.pile), None when it settled its own.
    """

    run_dir: Path
    status: str
    message: str
    lammps_message: str = ""
    seed: int | None = None
    lammps_heap_version: str = ""
    lammps_version: str = ""
    steps: Steps | None = None
    timings: Timings | None = None
    steady: SteadyVerdict | None = None
    bed: dict[str, Any] | None = None
    walls: dict[str, float] | None = None
    outputs: dict[str, Path] = field(default_factory=dict)
    settled_in: str | None = None
    document: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ reading
    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], run_dir: str | Path) -> RunSummary:
        """A summary from its JSON document (as written by the engine, or by a sweep for a
        run process that died without one: then only status and message are there)."""
        run_dir = Path(run_dir)
        steps = _steps(doc.get("steps"))
        timings = _timings(doc.get("timings"))
        steady = _steady(doc.get("steady"))
        outputs = {str(k): run_dir / str(v) for k, v in (doc.get("outputs") or {}).items()}
        return cls(
            run_dir=run_dir, status=str(doc.get("status", "")),
            message=str(doc.get("message", "")),
            lammps_message=str(doc.get("lammps_message") or ""), seed=doc.get("seed"),
            lammps_heap_version=str(doc.get("lammps_heap_version", "")),
            lammps_version=str(doc.get("lammps_version", "")), steps=steps,
            timings=timings, steady=steady, bed=doc.get("bed"), walls=doc.get("walls"),
            outputs=outputs, settled_in=doc.get("settled_in"), document=dict(doc),
        )  # fmt: skip

    @classmethod
    def load(cls, run_dir: str | Path) -> RunSummary:
        """The summary of ``run_dir``; RunDirError when it has none or it is damaged."""
        path = Path(run_dir) / SUMMARY
        doc = read_json(path)
        if doc is None or not isinstance(doc.get("status"), str):
            what = "is damaged" if path.exists() else "is missing"
            raise RunDirError(str(run_dir), f"summary.json {what} (the run has not finished)")
        return cls.from_dict(doc, run_dir)

    def to_dict(self) -> dict[str, Any]:
        """The summary.json document."""
        return dict(self.document)

    # ------------------------------------------------------------------ derived
    @property
    def exit_status(self) -> int:
        """The exit status ``lammps-heap run`` gives this run (docs, "Commands")."""
        return EXIT_STATUS.get(self.status, 1)

    @property
    def ok(self) -> bool:
        """True when the run ended with a steady flow and a complete averaging window."""
        return self.status == "done"

    @property
    def averaging_window(self) -> tuple[int, int] | None:
        """(first, last] step of the averaging window, or None."""
        return self.steps.averaging_window if self.steps else None

    # ------------------------------------------------------------------ mapping access
    def __getitem__(self, key: str) -> Any:
        return self.document[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.document)

    def __len__(self) -> int:
        return len(self.document)


def _steps(doc: Any) -> Steps | None:
    if not isinstance(doc, dict) or "final" not in doc:
        return None
    window = doc.get("averaging_window")
    return Steps(
        final=int(doc["final"]),
        tilt=None if doc.get("tilt") is None else int(doc["tilt"]),
        averaging_window=(int(window[0]), int(window[1])) if window else None,
        stopped_at_target_precision=bool(doc.get("stopped_at_target_precision", False)),
        block_steps=int(doc.get("block_steps", 0)),
        timestep=float(doc.get("timestep", math.nan)),
    )


def _timings(doc: Any) -> Timings | None:
    if not isinstance(doc, dict):
        return None
    stages = {
        name: StageTiming(
            float(t.get("wall_time_s", 0.0)),
            int(t.get("steps", 0)),
            float(t.get("steps_per_s", 0.0)),
            float(t.get("cpu_time_s", math.nan)),
        )
        for name, t in (doc.get("stages") or {}).items()
        if isinstance(t, dict)
    }
    return Timings(
        float(doc.get("wall_time_s", 0.0)),
        float(doc.get("steps_per_s", 0.0)),
        stages,
        float(doc.get("cpu_time_s", math.nan)),
    )


def _steady(doc: Any) -> SteadyVerdict | None:
    if not isinstance(doc, dict) or "status" not in doc:
        return None
    start = doc.get("start_step")
    rms = doc.get("rms_speed")
    return SteadyVerdict(
        status=str(doc["status"]),
        start_step=None if start is None else int(start),
        rms_speed=math.nan if rms is None else float(rms),
        reason=str(doc.get("reason", "")),
    )


# ---------------------------------------------------------------------- writing
def lammps_version() -> str:
    """The installed ``lammps`` wheel's version (recorded in config.toml and summary.json)."""
    try:
        from importlib.metadata import version

        return version("lammps")
    except Exception:  # pragma: no cover - metadata always present for the wheel
        return "unknown"


def timings_with_pile(
    origin: dict[str, Any] | None, timings: dict[str, dict[str, float]]
) -> dict[str, dict[str, float]]:
    """A run's stage timings with those of the stages its shared pile ran (``origin``:
    its from_pile.json; a run started from a pile replays them without running them)."""
    if not origin or not isinstance(origin.get("timings"), dict):
        return timings
    earlier = {k: v for k, v in origin["timings"].items() if isinstance(v, dict)}
    return {**earlier, **{k: v for k, v in timings.items() if k not in earlier}}


def summary_document(
    *,
    status: str,
    message: str,
    lammps_message: str,
    wall_time_s: float,
    protocol: Protocol,
    progress: Progress,
    timings: dict[str, dict[str, float]],
    monitor: list[dict[str, float]],
    origin: dict[str, Any] | None = None,
    cpu_time_s: float | None = None,
) -> dict[str, Any]:
    """summary.json's document from what the engine knows at the end of a run (``timings``:
    per stage, wall_time_s and steps; ``monitor``: the sampled series), all but its
    ``outputs``, which :func:`~lammps_heap.rundir.lifecycle.finish_run` adds once the files
    are final. The averaging window is given for a ``done`` run only. ``origin``: the
    from_pile.json of a run started from a shared pile (its stages' timings join the
    run's, and ``settled_in`` names it). ``cpu_time_s``: the run process's CPU time (every
    thread; on MPI ranks rank 0's), the point's core-seconds on one rank."""
    timings = timings_with_pile(origin, timings)
    steps_run = sum(t["steps"] for t in timings.values())
    run_wall = sum(t["wall_time_s"] for t in timings.values())
    window = None
    if progress.window_start is not None and status == "done":
        end = progress.window_end or progress.window_start + protocol.average_steps
        window = [progress.window_start, end]
    tail = [r for r in monitor if progress.tilt_step and r["step"] > progress.tilt_step]
    walls = None
    if tail:
        walls = {
            "mean_grains_on_wall_lo": float(np.mean([r["n_wall_lo"] for r in tail])),
            "mean_grains_on_wall_hi": float(np.mean([r["n_wall_hi"] for r in tail])),
        }
    document = {
        "status": status,
        "message": message,
        "lammps_message": lammps_message,
        "lammps_heap_version": __version__,
        "lammps_version": lammps_version(),
        "seed": protocol.seed,
        "steps": {
            "final": progress.step,
            "tilt": progress.tilt_step,
            "averaging_window": window,
            "stopped_at_target_precision": progress.window_end is not None,
            "block_steps": protocol.block_steps,
            "timestep": protocol.timestep,
        },
        "bed": progress.bed,
        "walls": walls,
        "steady": progress.steady,
        "timings": {
            "wall_time_s": wall_time_s,
            "cpu_time_s": cpu_time_s,
            "steps_per_s": steps_run / run_wall if run_wall > 0 else 0.0,
            "stages": timings,
        },
    }
    if origin:
        document["settled_in"] = origin.get("pile")
    return document
