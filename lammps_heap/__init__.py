"""lammps-heap: granular heap flows with LAMMPS's GRANULAR package.

Reproduces Camenen & Richard, "Characteristic lengths in granular piles exhibiting steady
surface flows": a vertical monolayer of polydisperse frictional spheres between two
frictional sidewalls, on a frozen bumpy bed, tilted by theta. Units: lengths in d, masses
in m, times in sqrt(d/g).

The public API (lammps_heap.api) is available from here, imported on first use so that
``import lammps_heap`` stays light::

    import lammps_heap as lh

    config = lh.load_config("examples/quick.toml", {"protocol.theta": 36})
    summary = lh.run_point(config, "runs/quick")      # a RunSummary
    result = lh.analyze("runs/quick")                 # an Analysis
    result.estimate("lambda")                         # Estimate(value, stderr)
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

from lammps_heap._version import __version__

# The public API: name -> the module that defines it, imported when first used (so that
# asking for load_config imports neither matplotlib nor Dask).
_CONFIG, _DECK, _RUNDIR, _ANALYSIS = (
    "lammps_heap.config", "lammps_heap.deck", "lammps_heap.rundir", "lammps_heap.analysis",
)  # fmt: skip
_SWEEP, _FIGURES, _PLOTS, _API_MODULE, _ERRORS = (
    "lammps_heap.sweep", "lammps_heap.sweep.figures", "lammps_heap.plots",
    "lammps_heap.api", "lammps_heap.errors",
)  # fmt: skip
_API = {
    "SimulationConfig": _CONFIG,
    "load_config": _CONFIG,
    "explain": _DECK,
    "render_deck": _DECK,
    "write_deck": _DECK,
    "RunSummary": _RUNDIR,
    "Analysis": _ANALYSIS,
    "CoarseAnalysis": _ANALYSIS,
    "Kernel": _ANALYSIS,
    "Sweep": "lammps_heap.sweep.grid",
    "load_sweep": "lammps_heap.sweep.grid",
    "SweepReport": "lammps_heap.sweep.execution",
    "SweepResults": "lammps_heap.sweep.results",
    "plot_l_nu_vs_tan_theta": _FIGURES,
    "plot_lambda_vs_h": _FIGURES,
    "plot_sweep": _FIGURES,
    "sweep_series": _FIGURES,
    "ProfileSeries": _PLOTS,
    "RunFigures": _PLOTS,
    "plot_mu_of_i": _PLOTS,
    "plot_run": _PLOTS,
    "plot_run_profiles": _PLOTS,
    "plot_snapshot": _PLOTS,
    "plot_solid_fraction": _PLOTS,
    "plot_time_series": _PLOTS,
    "plot_velocity": _PLOTS,
    "analyze": _API_MODULE,
    "load_analysis": _API_MODULE,
    "load_results": _API_MODULE,
    "load_summary": _API_MODULE,
    "run_point": _API_MODULE,
    "run_sweep": _API_MODULE,
    "LammpsHeapError": _ERRORS,
    "ConfigError": _ERRORS,
    "DeckError": _ERRORS,
    "RunError": _ERRORS,
    "RunDirError": _ERRORS,
    "RunInProgress": _ERRORS,
    "StoreError": _ERRORS,
    "AnalysisError": _ERRORS,
    "Estimate": "lammps_heap.analysis.fits",
    "FitResult": "lammps_heap.analysis.fits",
}

__all__ = [
    "Analysis",
    "AnalysisError",
    "CoarseAnalysis",
    "ConfigError",
    "DeckError",
    "Estimate",
    "FitResult",
    "Kernel",
    "LammpsHeapError",
    "ProfileSeries",
    "RunDirError",
    "RunError",
    "RunFigures",
    "RunInProgress",
    "RunSummary",
    "SimulationConfig",
    "StoreError",
    "Sweep",
    "SweepReport",
    "SweepResults",
    "__version__",
    "analyze",
    "explain",
    "load_analysis",
    "load_config",
    "load_results",
    "load_summary",
    "load_sweep",
    "plot_l_nu_vs_tan_theta",
    "plot_lambda_vs_h",
    "plot_mu_of_i",
    "plot_run",
    "plot_run_profiles",
    "plot_snapshot",
    "plot_solid_fraction",
    "plot_sweep",
    "plot_time_series",
    "plot_velocity",
    "render_deck",
    "run_point",
    "run_sweep",
    "sweep_series",
    "write_deck",
]

if TYPE_CHECKING:  # pragma: no cover - the names the lazy loader gives
    from lammps_heap.analysis import CoarseAnalysis, Kernel
    from lammps_heap.analysis.fits import Estimate, FitResult
    from lammps_heap.api import (
        Analysis,
        LammpsHeapError,
        ProfileSeries,
        RunFigures,
        RunSummary,
        SimulationConfig,
        Sweep,
        SweepReport,
        SweepResults,
        analyze,
        explain,
        load_analysis,
        load_config,
        load_results,
        load_summary,
        load_sweep,
        plot_l_nu_vs_tan_theta,
        plot_lambda_vs_h,
        plot_mu_of_i,
        plot_run,
        plot_run_profiles,
        plot_snapshot,
        plot_solid_fraction,
        plot_sweep,
        plot_time_series,
        plot_velocity,
        render_deck,
        run_point,
        run_sweep,
        sweep_series,
        write_deck,
    )
    from lammps_heap.errors import (
        AnalysisError,
        ConfigError,
        DeckError,
        RunDirError,
        RunError,
        RunInProgress,
        StoreError,
    )


# The subpackages and modules, imported on first use too (``lh.plots.plot_run``).
_SUBMODULES = (
    "analysis", "api", "cli", "config", "crosscheck", "deck", "engine", "errors", "outputs",
    "plots", "rundir", "session", "sweep",
)  # fmt: skip


def __getattr__(name: str) -> Any:
    import importlib

    if name in _SUBMODULES:
        return importlib.import_module(f"lammps_heap.{name}")
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'lammps_heap' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API, *_SUBMODULES})


def _starting_command_line() -> bool:
    """True while ``python -m lammps_heap`` or the ``lammps-heap`` script starts."""
    first = sys.argv[0] if sys.argv else ""
    return first == "-m" or os.path.basename(first) == "lammps-heap"


try:
    from lammps_heap._mpi import preload_mpi

    # Importing the package makes ``import lammps; lammps.lammps()`` work in this process.
    preload_mpi()
except KeyboardInterrupt:  # Ctrl-C while the command starts: exit as cli.main does
    if not _starting_command_line():
        raise
    print("lammps-heap: interrupted", file=sys.stderr)
    raise SystemExit(130) from None
