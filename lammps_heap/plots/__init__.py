"""Figures, drawn onto matplotlib axes you give or make (no pyplot state).

- :mod:`~lammps_heap.plots.common`: axes, the paper's labels, colours, saving;
- :mod:`~lammps_heap.plots.profiles`: depth profiles of one or several runs with their
  fits (:class:`ProfileSeries`);
- :mod:`~lammps_heap.plots.run`: the three pictures of one run (profiles, monitored time
  series, a snapshot of the pile), :func:`plot_run`.

A sweep's figures (the paper's Figs. 2 to 5) are lammps_heap.sweep.figures.
"""

from __future__ import annotations

from lammps_heap.plots.common import LABELS, colors, new_axes, new_figure, save
from lammps_heap.plots.profiles import (
    ProfileSeries,
    dense_flow_points,
    plot_line_relation,
    plot_mu_of_i,
    plot_solid_fraction,
    plot_velocity,
    top_of_pile,
)
from lammps_heap.plots.run import (
    FIGURE_FILES,
    RUN_FIGURES,
    RunFigures,
    last_snapshot,
    plot_run,
    plot_run_profiles,
    plot_snapshot,
    plot_time_series,
)

_colors = colors  # the name validation/study.py uses

__all__ = [
    "FIGURE_FILES",
    "LABELS",
    "RUN_FIGURES",
    "ProfileSeries",
    "RunFigures",
    "colors",
    "dense_flow_points",
    "last_snapshot",
    "new_axes",
    "new_figure",
    "plot_line_relation",
    "plot_mu_of_i",
    "plot_run",
    "plot_run_profiles",
    "plot_snapshot",
    "plot_solid_fraction",
    "plot_time_series",
    "plot_velocity",
    "save",
    "top_of_pile",
]
