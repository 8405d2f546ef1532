"""The measurements of a run: profiles with errors, the paper's fits, one result object.

- :mod:`~lammps_heap.analysis.measure`: :class:`Analysis` (profiles, every fit with value
  and standard error, ``to_dict``/``load``) and the functions that make one from a run
  directory or a table;
- :mod:`~lammps_heap.analysis.profiles`: depth profiles from ave/chunk blocks and
  snapshots, the momentum balance;
- :mod:`~lammps_heap.analysis.coarse_grain`: kernel coarse-grained depth fields from
  snapshots and contacts (:class:`CoarseAnalysis` holds their fits);
- :mod:`~lammps_heap.analysis.fits`: the paper's fits, pure functions on any profile;
- :mod:`~lammps_heap.analysis.stats`: statistical inefficiency, means with errors, the
  one replica-combination rule.
"""

from __future__ import annotations

from lammps_heap.analysis import coarse_grain, fits, profiles, stats
from lammps_heap.analysis.coarse_grain import Kernel
from lammps_heap.analysis.measure import (
    ANALYSIS,
    PRECISION_QUANTITIES,
    PROFILES_CG_CSV,
    PROFILES_CSV,
    QUANTITIES,
    Analysis,
    CoarseAnalysis,
    analyze_run_dir,
    analyze_table,
    averaging_window,
    cell_of,
    creep_diagnostics,
    fit_profiles,
    format_report,
    precision,
    read_profile_table,
    window_drift,
    write_analysis,
)
from lammps_heap.errors import AnalysisError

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
    "write_analysis",
]
