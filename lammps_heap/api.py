"""The package from Python: what the command line does, as functions that return objects.

``lammps_heap`` (``import lammps_heap as lh``) re-exports the functions defined here with
the rest of the public API (its one list: lammps_heap/__init__.py):

- configurations: :func:`load_config` (a TOML file, or the defaults, with overrides),
  :func:`render_deck`, :func:`write_deck`, :func:`explain`;
- one point: :func:`run_point` -> :class:`RunSummary`; :func:`analyze` (a run directory, a
  CSV table or a DataFrame) -> :class:`Analysis`; :func:`plot_run` (its pictures);
- sweeps: :func:`load_sweep` -> :class:`Sweep`; :func:`run_sweep` -> :class:`SweepReport`;
  :func:`load_results` -> :class:`SweepResults` (DataFrames); :func:`plot_sweep`;
- drawing onto your own matplotlib axes: :func:`plot_solid_fraction`,
  :func:`plot_velocity`, :func:`plot_mu_of_i` (one or several :class:`ProfileSeries`),
  :func:`plot_run_profiles`, :func:`plot_time_series`, :func:`plot_snapshot` (one run),
  :func:`plot_lambda_vs_h`, :func:`plot_l_nu_vs_tan_theta`, :func:`sweep_series` (a
  sweep).

Errors are :class:`~lammps_heap.errors.LammpsHeapError` subclasses whose messages name
Python arguments (``force=True``), not command-line flags. Library modules log through
:mod:`logging` (``logging.basicConfig(level=logging.INFO)`` shows a sweep's progress
lines); progress bars follow ``verbose`` (None: on a terminal or in a notebook).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pandas as pd

from lammps_heap import engine, rundir
from lammps_heap._mpi import auto_ranks, mpiexec_command, run_ranks
from lammps_heap.analysis import (
    Analysis,
    Kernel,
    analyze_run_dir,
    analyze_table,
    read_profile_table,
)
from lammps_heap.analysis.measure import SOLID_FRACTION, SOLID_FRACTIONS
from lammps_heap.config import Overrides, SimulationConfig, load_config
from lammps_heap.engine.reporters import default_reporters
from lammps_heap.errors import ConfigError, RunDirError, RunError
from lammps_heap.plots import plot_run
from lammps_heap.rundir import RunSummary
from lammps_heap.sweep import SweepResults

logger = logging.getLogger(__name__)

# Run statuses whose run directory holds data worth drawing.
DRAWN = ("done", "arrested", "not_steady")


def run_point(
    config: SimulationConfig | str | Path | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    ranks: int | None = None,
    verbose: bool | None = None,
    figures: bool = True,
    overrides: Overrides = None,
    pile: str | Path | None = None,
) -> RunSummary:
    """Run one parameter point into ``run_dir`` and return how it ended.

    ``config``: a :class:`SimulationConfig`, the path of a TOML configuration, or None
    (the paper's values), with ``overrides`` (``{"protocol.theta": 40}``) on top; None
    when resuming (``resume=True`` goes on from the newest checkpoint of ``run_dir``).
    ``force=True`` overwrites a directory that holds a run. ``ranks``: MPI ranks (None:
    ``lammps_heap._mpi.auto_ranks``: 2 for a pile of 500 grains or more on a machine with 2
    cores).
    The pile is built on one rank whatever ``ranks`` says (LAMMPS draws the grain
    diameters per rank, so a pile built on one rank is the same on every machine), and
    the ranks go on from its checkpoint; the trajectory from there depends on the ranks
    (the statistics do not), which summary.json's stage timings record.
    ``verbose``: progress bars (None: on a terminal or in a notebook). ``figures``: draw
    the run's pictures into ``run_dir`` when it ends (:func:`plot_run`). ``pile``: a settled
    pile's directory (a sweep's ``piles/<key>``, lammps_heap.rundir.pile) that this fresh
    run starts from instead of settling its own pile. A run directory holding pile.json
    is a pile's: its run stops once the pile is made (status ``settled``).

    The run directory is locked for the whole run, pictures included: one writer per run
    directory (a second gets :class:`~lammps_heap.errors.RunInProgress`). This is the one
    way into a run: ``lammps-heap run`` and a sweep's point processes call it too.
    """
    if ranks is not None and ranks < 1:
        raise ConfigError("{ranks|--ranks}", ranks, "must be >= 1")
    if not isinstance(config, SimulationConfig) and not resume:
        config = load_config(config, overrides)
    elif overrides and isinstance(config, SimulationConfig):
        raise ConfigError("overrides", overrides, "apply them with load_config(path, overrides)")
    with rundir.locked(run_dir, create=not resume):
        given = config if isinstance(config, SimulationConfig) else None
        if pile is not None and not resume:
            if given is None:  # pragma: no cover - config was loaded above
                raise ConfigError("config", None, "a fresh run needs a configuration")
            rundir.seed_from_pile(given, Path(run_dir), Path(pile), force=force)
            planned, path, resuming = rundir.plan_run(None, run_dir, resume=True)
        else:
            planned, path, resuming = rundir.plan_run(given, run_dir, resume=resume, force=force)
        ranks = auto_ranks(planned.grains.count) if ranks is None else ranks
        stop_after = rundir.pile_stop_after(path)
        if ranks == 1 or stop_after is not None:  # a shared pile is built on one rank
            reporters = default_reporters(path, verbose)
            summary = engine.HeapRun(planned, path, reporters, stop_after).execute(resume=resuming)
        else:
            summary = _run_on_ranks(planned, path, ranks, resuming, verbose)
        if figures and summary.status in DRAWN:
            try:
                plot_run(summary.run_dir)
            except Exception as exc:  # a picture is never worth a run
                logger.warning("%s: figures not drawn: %s", summary.run_dir, exc)
    return summary


def _run_on_ranks(
    config: SimulationConfig, path: Path, ranks: int, resuming: bool, verbose: bool | None
) -> RunSummary:
    """The prepared run directory run by ``ranks`` MPI processes of ``lammps-heap run
    --execute`` (each a :class:`~lammps_heap.engine.HeapRun`; rank 0 writes the files),
    after its pile is built here on one rank; the caller holds the lock."""
    if not (resuming and rundir.has_pile(path)):
        run = engine.HeapRun(config, path, default_reporters(path, verbose), rundir.PILE_STOP,
                             hand_over=True)  # fmt: skip
        summary = run.execute(resume=resuming)
        if summary.status != "interrupted" or run.stop.requested:
            return summary  # failed, or stopped by a signal: the run ends here
        resuming = True
    argv = ["run", "--execute", str(path), "--mode", "resume" if resuming else "fresh"]
    argv += ["--quiet"] if verbose is False else []
    command, env = mpiexec_command(ranks, argv)
    code = run_ranks(command, env)
    try:
        return RunSummary.load(path)
    except RunDirError:
        raise RunError(
            f"mpiexec exited with status {code} and no summary", run_dir=str(path)
        ) from None


def analyze(
    source: str | Path | pd.DataFrame,
    *,
    creep_window: tuple[float, float] | None = None,
    write: bool = True,
    coarse_grain: Kernel | bool = False,
    solid_fraction: str = SOLID_FRACTION,
) -> Analysis:
    """Profiles and the paper's fits of a run directory, a CSV profile table (columns y,
    phi, vx and optionally vx_err, phi_err, mu, inertial_number) or a DataFrame with those
    columns. ``creep_window`` (y_min, y_max in d) overrides the longest-run reading's
    window. A run directory gets analysis.json and profiles.csv written into it unless
    ``write=False``. ``coarse_grain``: a :class:`Kernel` (or True: the default Gaussian,
    w = 0.5 d) also fits kernel coarse-grained profiles of a run directory made with
    output.contacts = true (``result.coarse``, side by side with the binned fits;
    profiles_cg.csv). ``solid_fraction``: the 2D solid fraction the tanh fit takes in a
    run directory (``midplane``, ``projected`` or ``covered``;
    lammps_heap.analysis.profiles). ``lammps-heap analyze`` is this function."""
    if creep_window is not None:
        lo, hi = (float(v) for v in creep_window)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(
                "{creep_window|--creep-window}", f"{lo:g} {hi:g}",
                "needs Y_MIN < Y_MAX, both finite (y in d)",
            )  # fmt: skip
        creep_window = (lo, hi)
    if solid_fraction not in SOLID_FRACTIONS:
        raise ConfigError("{solid_fraction|--solid-fraction}", solid_fraction,
                          f"must be one of {', '.join(SOLID_FRACTIONS)}")  # fmt: skip
    kernel = Kernel() if coarse_grain is True else (coarse_grain or None)
    if isinstance(source, pd.DataFrame):
        if kernel is not None:
            raise ConfigError("{coarse_grain|--coarse-grain}", "table",
                              "needs a run directory, not a table")  # fmt: skip
        return analyze_table(source, source="table", creep_window=creep_window)
    path = Path(source)
    if path.is_dir():
        result = analyze_run_dir(
            path, creep_window=creep_window, kernel=kernel, solid_fraction=solid_fraction
        )
        if write:
            result.save(path)
        return result
    if path.is_file():
        if kernel is not None:
            raise ConfigError("{coarse_grain|--coarse-grain}", str(path),
                              "needs a run directory, not a table")  # fmt: skip
        table = read_profile_table(path)
        return analyze_table(table, source=str(path), creep_window=creep_window)
    raise ConfigError("{source|PATH}", str(path), "no such run directory or CSV file")


def load_results(out: str | Path) -> SweepResults:
    """The stored results of a sweep directory (results.csv, results_combined.csv,
    relations.csv as DataFrames; each point's analysis with ``.analysis(hash)``)."""
    return SweepResults.load(out)


def load_analysis(run_dir: str | Path) -> Analysis:
    """The stored analysis of a run directory (:meth:`Analysis.load`)."""
    return Analysis.load(run_dir)


def load_summary(run_dir: str | Path) -> RunSummary:
    """How a run ended (:meth:`RunSummary.load`)."""
    return RunSummary.load(run_dir)
