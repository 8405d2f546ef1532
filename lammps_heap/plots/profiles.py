"""Depth profiles of one or several runs with their fits, after Camenen & Richard, in the
paper's units (y/d, V_x/sqrt(gd), the disc solid fraction phi, mu, I).

Each series is a :class:`ProfileSeries`: a run's :class:`~lammps_heap.analysis.Analysis`
with a legend label. One run's pictures (lammps_heap.plots.run) and a sweep's figures
(lammps_heap.sweep.figures) are drawn with these functions.

- :func:`plot_solid_fraction`: phi(y) with the tanh fits (paper Fig. 2);
- :func:`plot_velocity`: V_x(y) in semi-log axes with the exponential creep fits (Fig. 3);
- :func:`plot_mu_of_i`: mu vs I of the dense-flow points with each fitted
  mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) (Fig. 5; Jop, Forterre & Pouliquen 2005);
- :func:`plot_line_relation`: points and a fitted straight line (the insets, Fig. 4).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from lammps_heap.analysis import Analysis, fits
from lammps_heap.plots.common import LABELS, colors, err, log_err, new_axes, note, positive_range


@dataclass(frozen=True)
class ProfileSeries:
    """One run's profiles and fits to draw: ``analysis`` (an
    :class:`~lammps_heap.analysis.Analysis`; a dict read from analysis.json is turned into
    one) and its ``profiles`` table, a legend ``label`` (mathtext), a plain ``name`` for
    notes, the tilt ``theta`` in degrees."""

    label: str
    name: str
    theta: float
    profiles: pd.DataFrame
    analysis: Analysis

    def __post_init__(self) -> None:
        if isinstance(self.analysis, dict):
            object.__setattr__(self, "analysis", Analysis.from_dict(self.analysis, self.profiles))

    @classmethod
    def of(
        cls, analysis: Analysis, label: str | None = None, theta: float = math.nan
    ) -> ProfileSeries:
        """A series of one analysis (its profiles table), labelled ``label`` (default: its
        source)."""
        text = label if label is not None else analysis.source
        return cls(text, text, theta, analysis.profiles, analysis)

    @property
    def phi_column(self) -> str:
        return self.analysis.phi_column or "phi_projected"

    def value(self, name: str) -> float | None:
        """A headline quantity (phi0, y0, l_nu, h, lambda, mu_s, ...), None without a fit."""
        est = self.analysis.estimate(name)
        return None if est is None else est.value

    def reason(self, name: str) -> str:
        return self.analysis.reason(name) or "no value"


def top_of_pile(series: Sequence[ProfileSeries], margin: float = 1.0) -> float | None:
    """The highest bin that holds grains (n_grains > 0.01) over the series, plus a margin:
    the bins above the pile are empty."""
    tops = [
        float(s.profiles["y"][s.profiles["n_grains"] > 0.01].max())
        for s in series
        if "n_grains" in s.profiles and (s.profiles["n_grains"] > 0.01).any()
    ]
    return max(tops) + margin if tops else None


def plot_solid_fraction(
    series: Sequence[ProfileSeries], ax: Axes | None = None, notes: list[str] | None = None
) -> Axes:
    """phi(y) per series (y/d up, phi across) with error bars and the tanh fit
    phi0/2 (1 + tanh(-(y - y0)/l_nu)) dashed."""
    ax = new_axes(ax)
    for s, color in zip(series, colors(len(series)), strict=True):
        t = s.profiles
        if s.phi_column not in t:
            note(notes, f"solid fraction: {s.name}: no column {s.phi_column}")
            continue
        ax.errorbar(t[s.phi_column], t["y"], xerr=err(t, s.phi_column), fmt="-", lw=1.2,
                    elinewidth=0.6, color=color, label=s.label)  # fmt: skip
        phi0, y0, l_nu = s.value("phi0"), s.value("y0"), s.value("l_nu")
        if phi0 is None or y0 is None or l_nu is None:
            note(notes, f"solid fraction: {s.name}: no tanh fit ({s.reason('l_nu')})")
            continue
        y = np.linspace(t["y"].min(), t["y"].max(), 300)
        ax.plot(fits.tanh_profile(y, phi0, y0, l_nu), y, "--", lw=0.8, color=color)
    ax.set_xlabel(LABELS["phi"])
    ax.set_ylabel(LABELS["y"])
    ax.set_xlim(left=0)
    ax.set_ylim(0, top_of_pile(series))
    if series:
        ax.legend(loc="upper right", fontsize="small", frameon=False)
    return ax


def _line(relation: fits.FitResult | dict[str, Any] | None) -> tuple[float, float, tuple] | None:
    """(slope, intercept, x range) of a fitted line (a FitResult of fits.fit_line, or a
    row of relations.csv as a dict); None when there is no line."""
    if relation is None:
        return None
    if isinstance(relation, fits.FitResult):
        if not relation.ok or relation.window is None:
            return None
        return relation["slope"].value, relation["intercept"].value, relation.window
    slope = relation.get("slope", math.nan)
    if not np.isfinite(slope):
        return None
    return slope, relation["intercept"], (relation["x_min"], relation["x_max"])


def plot_line_relation(
    table: pd.DataFrame,
    x: str,
    y: str,
    relation: fits.FitResult | dict[str, Any] | None,
    ax: Axes | None = None,
    xerr: str | None = None,
    color: Any = "k",
    label: str | None = None,
) -> Axes:
    """Points (x, y) with error bars and, when it exists, the fitted line
    y = slope x + intercept (``relation``, from fits.fit_line) over its x range."""
    ax = new_axes(ax)
    if len(table):
        ax.errorbar(table[x], table[y], yerr=err(table, y),
                    xerr=err(table, xerr) if xerr else None, fmt="o", ms=4, capsize=2,
                    color=color, label=label)  # fmt: skip
    line = _line(relation)
    if line is not None:
        slope, intercept, (lo, hi) = line
        xs = np.linspace(lo, hi, 50)
        ax.plot(xs, slope * xs + intercept, "-", lw=1, color=color)
    return ax


def plot_velocity(
    series: Sequence[ProfileSeries],
    ax: Axes | None = None,
    log: bool = True,
    notes: list[str] | None = None,
) -> Axes:
    """V_x(y) per series; in semi-log axes (log V_x) with the creep fit
    V_x = v0 exp((y - y_ref)/lambda) dashed over its window. The semi-log axes show the
    bins where V_x exceeds its standard error (below that the sign is noise)."""
    ax = new_axes(ax)
    for s, color in zip(series, colors(len(series)), strict=True):
        t = s.profiles
        error = err(t, "vx")
        sel = t[(t["vx"] > 0) & (t["vx"] > (0 if error is None else error))] if log else t
        xerr = err(sel, "vx")
        if log and xerr is not None:
            xerr = log_err(sel["vx"].to_numpy(float), xerr)
        ax.errorbar(sel["vx"], sel["y"], xerr=xerr, fmt="-", lw=1.2,
                    elinewidth=0.6, color=color, label=s.label)  # fmt: skip
        if not log:
            continue
        creep = s.analysis.creep
        if not creep.ok or creep.window is None:
            note(notes, f"velocity: {s.name}: no creep fit ({creep.reason or 'none'})")
            continue
        lo, hi = creep.window
        y = np.linspace(lo, hi, 50)
        v = creep["v0"].value * np.exp((y - creep["y_ref"].value) / creep["lambda"].value)
        ax.plot(v, y, "--", lw=1.5, color=color)
    if log:
        ax.set_xscale("log")
        low, high = positive_range(ax)
        if low is not None:  # a glued bed bin can creep at 1e-20: keep 7 decades
            ax.set_xlim(left=max(low, 1e-7 * high) / 2)
    ax.set_xlabel(LABELS["vx"])
    ax.set_ylabel(LABELS["y"])
    ax.set_ylim(0, top_of_pile(series))
    return ax


def dense_flow_points(s: ProfileSeries) -> pd.DataFrame | None:
    """The rows of a profile that entered its mu(I) fit: phi >= 0.8 phi0, above the creep
    window and the bed, below the free surface y0 (fits.dense_flow_mask)."""
    t = s.profiles
    phi0, y0 = s.value("phi0"), s.value("y0")
    if phi0 is None or y0 is None or not {"mu", "inertial_number"} <= set(t.columns):
        return None
    window = s.analysis.creep.window
    mask = fits.dense_flow_mask(t["y"], t[s.phi_column], phi0, window)
    mask &= (t["y"] <= y0).to_numpy() & (t["inertial_number"] > 0).to_numpy()
    return t[mask]


def plot_mu_of_i(
    series: Sequence[ProfileSeries], ax: Axes | None = None, notes: list[str] | None = None
) -> Axes:
    """mu vs I of the dense-flow points per series (error bars), and each fitted
    mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) over its range of I."""
    ax = new_axes(ax)
    for s, color in zip(series, colors(len(series)), strict=True):
        dense = dense_flow_points(s)
        if dense is None or dense.empty:
            note(notes, f"mu(I): {s.name}: no dense-flow points")
            continue
        i_err = err(dense, "inertial_number")
        if i_err is not None:
            i_err = log_err(dense["inertial_number"].to_numpy(float), i_err)
        ax.errorbar(dense["inertial_number"], dense["mu"], yerr=err(dense, "mu"),
                    xerr=i_err, fmt="o", ms=3, elinewidth=0.6, color=color,
                    label=s.label)  # fmt: skip
        mu_s, mu_2, i0 = s.value("mu_s"), s.value("mu_2"), s.value("I0")
        if mu_s is None or mu_2 is None or i0 is None:
            note(notes, f"mu(I): {s.name}: no mu(I) fit ({s.reason('mu_s')})")
            continue
        i = np.geomspace(dense["inertial_number"].min(), dense["inertial_number"].max(), 100)
        ax.plot(i, fits.mu_of_i(i, mu_s, mu_2, i0), "--", lw=1, color=color)
    ax.set_xscale("log")
    ax.set_xlabel(LABELS["I"])
    ax.set_ylabel(LABELS["mu"])
    return ax
