"""The measurements of a run: profiles with errors, the paper's fits, one result object.

- :mod:`~lammps_heap.analysis.results`: :class:`Analysis` (profiles, every fit with value
  and standard error, ``to_dict``/``load``) and :class:`CoarseAnalysis`;
- :mod:`~lammps_heap.analysis.measure`: the pipeline that makes one from a run directory
  or a table; :mod:`~lammps_heap.analysis.report`: its account for the terminal;
- :mod:`~lammps_heap.analysis.profiles`: profiles in y (the height above the floor)
  from ave/chunk blocks and snapshots, the momentum balance;
- :mod:`~lammps_heap.analysis.coarse_grain`: kernel coarse-grained fields in y from
  snapshots and contacts (:class:`CoarseAnalysis` holds their fits);
- :mod:`~lammps_heap.analysis.fits`: the paper's fits, pure functions on any profile;
- :mod:`~lammps_heap.analysis.stats`: statistical inefficiency, means with errors, the
  one replica-combination rule.
"""

from __future__ import annotations

from lammps_heap.analysis import coarse_grain, fits, profiles, stats
from lammps_heap.analysis.coarse_grain import Kernel
from lammps_heap.analysis.measure import (
    PRECISION_QUANTITIES,
    analyze_run_dir,
    analyze_table,
    averaging_window,
    cell_of,
    creep_diagnostics,
    fit_profiles,
    precision,
    window_drift,
    window_estimates,
)
from lammps_heap.analysis.report import format_report
from lammps_heap.analysis.results import (
    ANALYSIS,
    PROFILES_CG_CSV,
    PROFILES_CSV,
    QUANTITIES,
    Analysis,
    CoarseAnalysis,
    write_analysis,
)
from lammps_heap.errors import AnalysisError
from lammps_heap.outputs import read_profile_table

__all__ = [
    "ANALYSIS",
    "PRECISION_QUANTITIES",
    "PROFILES_CG_CSV",
    "PROFILES_CSV",
    "QUANTITIES",
    "Analysis",
    "AnalysisError",
    "CoarseAnalysis",
    "Kernel",
    "analyze_run_dir",
    "analyze_table",
    "averaging_window",
    "cell_of",
    "coarse_grain",
    "creep_diagnostics",
    "fit_profiles",
    "fits",
    "format_report",
    "precision",
    "profiles",
    "read_profile_table",
    "stats",
    "window_drift",
    "window_estimates",
    "write_analysis",
]
