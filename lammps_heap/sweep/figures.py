"""The paper's figures of a sweep, drawn from its :class:`SweepResults`.

In SWEEP_DIR/figures/, PNG and PDF (per friction pair, a suffix such as
``_mu_g0.3_mu_w1`` when the sweep has several):

- solid_fraction*: phi(y) per angle, with l_nu vs tan(theta) and its straight-line fit as
  an inset (paper Fig. 2);
- velocity*: V_x(y) in semi-log axes with the exponential creep fits, a linear inset
  (paper Fig. 3);
- mu_of_i*: mu vs I of the dense-flow points per angle, with each angle's fitted mu(I)
  (paper Fig. 5);
- lambda_vs_h: lambda vs h with the affine fits, (a) at fixed mu_g varying mu_w, (b) at
  fixed mu_w varying mu_g (paper Fig. 4).

A series whose fit or data is missing is left out and the omission noted (notes.txt).
Each drawing takes ``ax`` (a new figure when None) and returns the axes, so a notebook can
compose its own figure from a sweep's series (:func:`sweep_series`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from lammps_heap import rundir
from lammps_heap.analysis import Analysis
from lammps_heap.errors import LammpsHeapError
from lammps_heap.plots.common import (
    LABELS,
    MU_G,
    MU_W,
    SHORT,
    colors,
    label_inset,
    new_axes,
    new_figure,
    note,
    save,
)
from lammps_heap.plots.profiles import (
    ProfileSeries,
    plot_line_relation,
    plot_mu_of_i,
    plot_solid_fraction,
    plot_velocity,
)
from lammps_heap.sweep.grid import SEED, THETA
from lammps_heap.sweep.results import SweepResults, parameter_columns, rows_with
from lammps_heap.sweep.store import FINISHED_OK

FIGURES = "figures"
NOTES = "notes.txt"


def sweep_series(results: SweepResults, group_rows: pd.DataFrame) -> list[ProfileSeries]:
    """For each angle of a group (rows of ``results.table``): the first finished replica
    that has stored profiles, as a series labelled by its angle."""
    series = []
    for theta in sorted(group_rows[THETA].unique()):
        rows = group_rows[group_rows[THETA] == theta].sort_values("replica")
        for _, row in rows.iterrows():
            path = results.out / row["dir"]
            if row["status"] not in FINISHED_OK or not (path / rundir.PROFILES_CSV).exists():
                continue
            table = pd.read_csv(path / rundir.PROFILES_CSV)
            try:
                analysis = Analysis.load(path)
            except LammpsHeapError:  # profiles without their analysis: draw the data
                analysis = Analysis.from_dict({}, table)
            status = "" if row["status"] == "done" else f" ({row['status']})"
            label = f"$\\theta = {theta:g}^\\circ${status}"
            series.append(ProfileSeries(label, f"theta={theta:g}", float(theta),
                                        analysis.profiles, analysis))  # fmt: skip
            break
    return series


def plot_l_nu_vs_tan_theta(
    results: SweepResults, params: dict[str, Any], ax: Axes | None = None,
    notes: list[str] | None = None, title: str = "",
) -> Axes:  # fmt: skip
    """l_nu vs tan(theta) of one group (replicas combined) with its straight line."""
    ax = new_axes(ax)
    comb = rows_with(results.combined, params)
    points = comb[np.isfinite(comb["l_nu"])].copy()
    points["tan_theta"] = np.tan(np.radians(points[THETA].astype(float)))
    relation = results.relation("l_nu_vs_tan_theta", params)
    if relation is None or not relation.ok:
        why = relation.reason if relation is not None else "no relation row"
        note(notes, f"l_nu vs tan(theta), {title}: no line fit ({why})")
    return plot_line_relation(points, "tan_theta", "l_nu", relation, ax=ax)


def _reading(results: SweepResults) -> str:
    """The lambda reading of a sweep's results (older results.csv: the longest run)."""
    table = results.combined if "reading" in results.combined else results.table
    if "reading" in table and len(table) and isinstance(table["reading"].iloc[0], str):
        return str(table["reading"].iloc[0])
    return "lambda"


def plot_lambda_vs_h(
    results: SweepResults, fixed: str, ax: Axes | None = None, notes: list[str] | None = None
) -> Axes:
    """lambda vs h of the flowing points (replicas combined) with the affine fits
    lambda = slope h + intercept, one series per friction pair sharing the value of
    ``fixed`` (material.mu_g or material.mu_w) that has the most pairs. lambda is the
    sweep's reading (``[analysis] reading``, results.csv's ``reading`` column); points
    whose window the bed bends are drawn open and stay out of the lines."""
    ax = new_axes(ax)
    other = MU_W if fixed == MU_G else MU_G
    groups = list(results.groups())
    if not groups:
        note(notes, "lambda vs h: no points")
        return ax
    reading = _reading(results)
    counts: dict[float, int] = {}
    for params, _ in groups:
        counts[params[fixed]] = counts.get(params[fixed], 0) + 1
    value = max(counts, key=lambda v: (counts[v], -v))
    chosen = [(p, part) for p, part in groups if p[fixed] == value]
    for (params, part), color in zip(chosen, colors(len(chosen)), strict=True):
        flowing = part[(part["status"] == "done") & np.isfinite(part["h"])
                       & np.isfinite(part[reading])]  # fmt: skip
        label = f"{SHORT[other]} = {params[other]:g}"
        if flowing.empty:
            note(notes, f"lambda vs h: {label}: no flowing point with both h and {reading}")
            continue
        bed = flowing["bed_limited"].astype(bool) if "bed_limited" in flowing else None
        if bed is not None and bed.any():
            ax.errorbar(
                flowing["h"][bed], flowing[reading][bed], xerr=flowing["h_err"][bed],
                yerr=flowing[f"{reading}_err"][bed], fmt="o", mfc="none", color=color,
                label=f"{label}, bed-limited",
            )  # fmt: skip
            flowing = flowing[~bed]
        rel = results.relation("lambda_vs_h", params)
        if rel is None or not rel.ok:
            why = rel.reason if rel is not None else "no relation row"
            note(notes, f"lambda vs h: {label}: no affine fit ({why})")
        plot_line_relation(flowing, "h", reading, rel, ax=ax, xerr="h", color=color,
                           label=label)  # fmt: skip
    ax.set_title(f"{SHORT[fixed]} = {value:g}", fontsize="medium")
    ax.set_xlabel(LABELS["h"])
    ax.set_ylabel(LABELS.get(reading, LABELS["lambda"]))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", frameon=False)
    return ax


def _suffix(params: dict[str, Any], varying: Sequence[str]) -> str:
    parts = [f"{SHORT.get(k, k.split('.')[-1])}{params[k]:g}" for k in varying]
    return ("_" + "_".join(parts)) if parts else ""


def _title(params: dict[str, Any], keys: Sequence[str]) -> str:
    return ", ".join(f"{SHORT.get(k, k.split('.')[-1])} = {params[k]:g}" for k in keys)


def plot_sweep(results: SweepResults | str | Path) -> tuple[list[Path], list[str]]:
    """Draw every figure of a sweep (its :class:`SweepResults`, or its directory, whose
    stored tables are read) into SWEEP_DIR/figures/; returns (files written, notes on
    what was left out)."""
    if not isinstance(results, SweepResults):
        results = SweepResults.load(results)
    folder = results.out / FIGURES
    folder.mkdir(exist_ok=True)
    notes: list[str] = []
    written: list[Path] = []
    group_keys = [c for c in parameter_columns(results.axes) if c not in (THETA, SEED)]
    combined = results.combined
    varying = [k for k in group_keys if combined[k].nunique(dropna=False) > 1]
    for params, part in results.groups(results.table):
        series = sweep_series(results, part)
        tag, title = _suffix(params, varying), _title(params, [MU_G, MU_W])
        if not series:
            notes.append(f"{title}: no finished point with profiles: no profile figures")
            continue
        written += _profile_figures(results, folder, tag, title, params, series, notes)
    fig = new_figure((10, 4.2))
    left, right = fig.subplots(1, 2)
    plot_lambda_vs_h(results, MU_G, ax=left, notes=notes)
    plot_lambda_vs_h(results, MU_W, ax=right, notes=notes)
    written += save(fig, folder, "lambda_vs_h")
    text = "\n".join(notes) + ("\n" if notes else "")
    rundir.atomic_write_text(folder / NOTES, text or "every series was drawn\n")
    return written, notes


def _profile_figures(
    results: SweepResults,
    folder: Path,
    tag: str,
    title: str,
    params: dict[str, Any],
    series: list[ProfileSeries],
    notes: list[str],
) -> list[Path]:
    written = []
    # Solid fraction with l_nu vs tan(theta) inset.
    ax = plot_solid_fraction(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    inset = ax.inset_axes((0.14, 0.12, 0.4, 0.4))  # below the surface, left of the bulk
    plot_l_nu_vs_tan_theta(results, params, ax=inset, notes=notes, title=title)
    label_inset(inset, LABELS["tan"], LABELS["l_nu"])
    written += save(ax.figure, folder, f"solid_fraction{tag}")
    # Velocity, semi-log with a linear inset.
    ax = plot_velocity(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="lower right", fontsize="small", frameon=False)
    inset = ax.inset_axes((0.08, 0.55, 0.35, 0.4))
    plot_velocity(series, ax=inset, log=False)
    label_inset(inset, LABELS["vx"], LABELS["y"])
    written += save(ax.figure, folder, f"velocity{tag}")
    # mu(I).
    ax = plot_mu_of_i(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", frameon=False)
    written += save(ax.figure, folder, f"mu_of_i{tag}")
    return written
