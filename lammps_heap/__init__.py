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

from typing import TYPE_CHECKING, Any

# First: on the command line, importing it defers Ctrl-C until cli.main can answer it.
from lammps_heap import _interrupt
from lammps_heap._mpi import preload_mpi
from lammps_heap._version import __version__

if TYPE_CHECKING:  # pragma: no cover
    # The public API, its one list: each name from the module that defines it. Type
    # checkers read these imports; at run time they are not run, the lazy loader below
    # reads them instead (_API) and imports a name's module when the name is first used,
    # so that asking for load_config imports neither matplotlib nor Dask.
    from lammps_heap.analysis import Analysis, CoarseAnalysis, Kernel
    from lammps_heap.analysis.fits import Estimate, FitResult
    from lammps_heap.api import (
        analyze,
        load_analysis,
        load_results,
        load_summary,
        run_point,
    )
    from lammps_heap.config import SimulationConfig, load_config
    from lammps_heap.deck import explain, render_deck, write_deck
    from lammps_heap.errors import (
        AnalysisError,
        ConfigError,
        DeckError,
        LammpsHeapError,
        RunDirError,
        RunError,
        RunInProgress,
        StoreError,
    )
    from lammps_heap.plots import (
        ProfileSeries,
        RunFigures,
        plot_mu_of_i,
        plot_run,
        plot_run_profiles,
        plot_snapshot,
        plot_solid_fraction,
        plot_time_series,
        plot_velocity,
    )
    from lammps_heap.rundir import RunSummary
    from lammps_heap.sweep.execution import SweepReport, run_sweep
    from lammps_heap.sweep.figures import (
        plot_l_nu_vs_tan_theta,
        plot_lambda_vs_h,
        plot_sweep,
        sweep_series,
    )
    from lammps_heap.sweep.grid import Sweep, load_sweep
    from lammps_heap.sweep.results import SweepResults


def _public_api() -> dict[str, str]:
    """name -> module of each import under ``if TYPE_CHECKING`` above (this file's
    syntax tree: 5 ms at import, measured)."""
    import ast

    with open(__file__, encoding="utf-8") as handle:
        tree = ast.parse(handle.read())
    block = next(
        n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"
    )
    return {
        alias.name: node.module
        for node in block.body
        if isinstance(node, ast.ImportFrom) and node.module
        for alias in node.names
    }


_API = _public_api()
__all__ = sorted([*_API, "__version__"])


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


# Importing the package makes ``import lammps; lammps.lammps()`` work in this process.
preload_mpi()
