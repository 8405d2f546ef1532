"""Observers of a run (after OpenMM's reporters): progress bars and the run log.

The engine calls every reporter at the start and end of each stage, after each chunk of
steps, and with one-line messages. Reporters only observe; they never change a run.

Progress bars follow a ``verbose`` argument (:func:`progress_wanted`): True shows them,
False never, None (the default) on a terminal or in a Jupyter notebook. The bars are
``tqdm.auto``'s, and so is the notebook test: a widget where it draws one.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, TextIO

from lammps_heap import rundir


def notebook_bars() -> bool:
    """Whether ``tqdm.auto`` draws its bars as notebook widgets here, by its own test (a
    Jupyter kernel with ipywidgets; not IPython in a terminal, qtconsole or Spyder): it
    imports ``tqdm.notebook`` for that only."""
    from tqdm.auto import tqdm

    notebook = sys.modules.get("tqdm.notebook")
    return notebook is not None and issubclass(tqdm, notebook.tqdm)


def progress_wanted(verbose: bool | None, stream: TextIO | None = None) -> bool:
    """Whether to draw progress bars: ``verbose`` when given, else on a terminal (the
    stream, stderr by default) or in a notebook (:func:`notebook_bars`)."""
    if verbose is not None:
        return verbose
    stream = stream or sys.stderr
    return bool(getattr(stream, "isatty", lambda: False)()) or notebook_bars()


def progress_bar(**kwargs: Any) -> Any:
    """A ``tqdm.auto`` bar: the notebook widget in Jupyter (it writes to the notebook,
    whatever ``file`` says), text on ``file`` elsewhere."""
    from tqdm.auto import tqdm

    return tqdm(**kwargs)


class Reporter:
    """Base reporter: every hook is optional."""

    def stage_started(self, stage: str, step: int, target: int, timestep: float) -> None:
        """A stage that runs from ``step`` to at most ``target`` begins."""

    def advanced(self, step: int, monitor: dict[str, Any]) -> None:
        """A chunk ended at ``step``; ``monitor`` holds the sampled series."""

    def stage_finished(self, stage: str, step: int) -> None:
        """The stage's run ended at ``step``."""

    def message(self, text: str) -> None:
        """A line worth keeping (stage timings, steady-state verdicts, status)."""

    def close(self) -> None:
        """The run is over."""


class ProgressBar(Reporter):
    """A tqdm bar per stage: simulated time, steps/s, ETA, and the flow's vital signs."""

    def __init__(self, stream: Any = None) -> None:
        self.stream = stream or sys.stderr
        self.bar: Any = None
        self.timestep = 0.0

    def stage_started(self, stage: str, step: int, target: int, timestep: float) -> None:
        self.timestep = timestep
        self.bar = progress_bar(
            total=target - step,
            desc=f"{stage:>7s}",
            unit="step",
            unit_scale=True,
            file=self.stream,
            dynamic_ncols=True,
            leave=True,
        )
        self._start = step

    def advanced(self, step: int, monitor: dict[str, Any]) -> None:
        if self.bar is None:
            return
        self.bar.update(step - self._start - self.bar.n)
        self.bar.set_postfix_str(
            f"t={step * self.timestep:.1f} KE={monitor['ke_mobile']:.3g} "
            f"Q={monitor['flow_rate']:.3g} walls={monitor['n_wall_lo']:.0f}/"
            f"{monitor['n_wall_hi']:.0f}",
            refresh=False,
        )

    def stage_finished(self, stage: str, step: int) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def close(self) -> None:
        self.stage_finished("", 0)


class RunLog(Reporter):
    """One timestamped line per event in RUN_DIR/run.log (appended, flushed at once)."""

    def __init__(self, run_dir: Path) -> None:
        # absolute: the engine works inside the run directory
        self.run_dir = Path(run_dir).resolve()
        self.path = self.run_dir / rundir.RUN_LOG

    def _write(self, text: str) -> None:
        rundir.append_run_log(self.run_dir, text)

    def stage_started(self, stage: str, step: int, target: int, timestep: float) -> None:
        self._write(f"stage {stage}: from step {step}, at most to {target}")

    def message(self, text: str) -> None:
        self._write(text)


def default_reporters(
    run_dir: Path, verbose: bool | None = None, rank: int = 0, *, quiet: bool | None = None
) -> list[Reporter]:
    """The run log always; progress bars when :func:`progress_wanted` (``quiet=True`` is
    ``verbose=False``); rank 0 only."""
    if rank != 0:
        return []
    if quiet:
        verbose = False
    reporters: list[Reporter] = [RunLog(run_dir)]
    if progress_wanted(verbose):
        reporters.append(ProgressBar())
    return reporters
