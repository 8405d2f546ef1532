"""The figures of a sweep, after Camenen & Richard, drawn from its stored results.

Figures are built as matplotlib ``Figure`` objects rendered by the Agg canvas (no pyplot
state). Every drawing function takes ``ax=None`` (a new figure) and returns the axes.
Units are the paper's: lengths y/d, h/d, lambda/d, velocities V_x/sqrt(gd), the disc
solid fraction phi, the friction coefficient mu and the inertial number I.

- solid_fraction*.png/pdf: phi(y) per angle, with l_nu vs tan(theta) and its straight-line
  fit as an inset (paper Fig. 2).
- velocity*.png/pdf: V_x(y) in semi-log axes with the exponential creep fits, a linear
  inset (paper Fig. 3).
- lambda_vs_h.png/pdf: lambda vs h with the affine fits, (a) at fixed mu_g varying mu_w,
  (b) at fixed mu_w varying mu_g (paper Fig. 4).
- mu_of_i*.png/pdf: mu vs I of the dense-flow points per angle, with each angle's fitted
  mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) (paper Fig. 5; Jop, Forterre & Pouliquen 2005).

A series whose fit or data is missing is left out and the omission noted (notes.txt).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lammps_heap import fits, rundir
from lammps_heap import sweep as sw
from lammps_heap.errors import ConfigError

FIGURES = "figures"
NOTES = "notes.txt"
MU_G, MU_W = "material.mu_g", "material.mu_w"
LABELS = {
    "y": "$y/d$",
    "vx": r"$V_x/\sqrt{gd}$",
    "phi": r"$\phi$",
    "lambda": r"$\lambda/d$",
    "h": "$h/d$",
    "l_nu": r"$l_\nu/d$",
    "tan": r"$\tan\theta$",
    "mu": r"$\mu$",
    "I": "$I$",
}
SHORT = {"protocol.theta": "theta", MU_G: "mu_g", MU_W: "mu_w", "geometry.gap": "gap"}


@dataclass(frozen=True)
class ProfileSeries:
    """One point's stored profiles (profiles.csv) and analysis (analysis.json)."""

    label: str  # for the legend (mathtext)
    name: str  # for notes (plain text)
    theta: float
    profiles: pd.DataFrame
    analysis: dict[str, Any]

    @property
    def phi_column(self) -> str:
        return self.analysis.get("phi_column") or "phi_disc"

    def value(self, name: str) -> float | None:
        entry = self.analysis.get(name) or {}
        return entry.get("value")


def top_of_pile(series: Sequence[ProfileSeries], margin: float = 1.0) -> float | None:
    """The highest bin that holds grains (n_grains > 0.01) over the series, plus a margin:
    the bins above the pile are empty."""
    tops = [
        float(s.profiles["y"][s.profiles["n_grains"] > 0.01].max())
        for s in series
        if "n_grains" in s.profiles and (s.profiles["n_grains"] > 0.01).any()
    ]
    return max(tops) + margin if tops else None


def _new_axes(ax: Axes | None, size: tuple[float, float] = (5.5, 4.5)) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.0, 0.85, max(n, 1))]


def _err(table: pd.DataFrame, name: str) -> np.ndarray | None:
    col = f"{name}_err"
    if col not in table:
        return None
    err = table[col].to_numpy(dtype=float)
    return np.where(np.isfinite(err), err, 0.0)


def _positive_range(ax: Axes) -> tuple[float | None, float]:
    """The smallest and largest positive x of the lines drawn on ``ax``."""
    xs = [np.asarray(line.get_xdata(), float) for line in ax.get_lines()]
    xs = [x[x > 0] for x in xs if len(x)]
    xs = [x for x in xs if len(x)]
    if not xs:
        return None, 0.0
    return float(min(x.min() for x in xs)), float(max(x.max() for x in xs))


def _log_err(value: np.ndarray, err: np.ndarray) -> np.ndarray:
    """Asymmetric error bars for log axes: the lower bar stops at a tenth of the value."""
    return np.vstack([np.minimum(err, 0.9 * value), err])


# ---------------------------------------------------------------------- drawing functions
def plot_solid_fraction(
    series: Sequence[ProfileSeries], ax: Axes | None = None, notes: list[str] | None = None
) -> Axes:
    """phi(y) per angle (y/d up, phi across) with error bars and the tanh fit
    phi0/2 (1 + tanh(-(y - y0)/l_nu)) dashed."""
    ax = _new_axes(ax)
    for s, color in zip(series, _colors(len(series)), strict=True):
        t = s.profiles
        if s.phi_column not in t:
            _note(notes, f"solid fraction: {s.name}: no column {s.phi_column}")
            continue
        ax.errorbar(t[s.phi_column], t["y"], xerr=_err(t, s.phi_column), fmt="-", lw=1.2,
                    elinewidth=0.6, color=color, label=s.label)  # fmt: skip
        phi0, y0, l_nu = s.value("phi0"), s.value("y0"), s.value("l_nu")
        if None in (phi0, y0, l_nu):
            _note(notes, f"solid fraction: {s.name}: no tanh fit ({_reason(s, 'l_nu')})")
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


def plot_line_relation(
    table: pd.DataFrame,
    x: str,
    y: str,
    relation: dict[str, Any] | None,
    ax: Axes | None = None,
    xerr: str | None = None,
    color: Any = "k",
    label: str | None = None,
) -> Axes:
    """Points (x, y) with error bars and, when it exists, the fitted line
    y = slope x + intercept over the points' x range."""
    ax = _new_axes(ax)
    if len(table):
        ax.errorbar(table[x], table[y], yerr=_err(table, y),
                    xerr=_err(table, xerr) if xerr else None, fmt="o", ms=4, capsize=2,
                    color=color, label=label)  # fmt: skip
    if relation is not None and np.isfinite(relation.get("slope", math.nan)):
        xs = np.linspace(relation["x_min"], relation["x_max"], 50)
        ax.plot(xs, relation["slope"] * xs + relation["intercept"], "-", lw=1, color=color)
    return ax


def plot_velocity(
    series: Sequence[ProfileSeries],
    ax: Axes | None = None,
    log: bool = True,
    notes: list[str] | None = None,
) -> Axes:
    """V_x(y) per angle; in semi-log axes (log V_x) with the creep fit
    V_x = v0 exp((y - y_ref)/lambda) dashed over its window. The semi-log axes show the
    bins where V_x exceeds its standard error (below that the sign is noise)."""
    ax = _new_axes(ax)
    for s, color in zip(series, _colors(len(series)), strict=True):
        t = s.profiles
        err = _err(t, "vx")
        sel = t[(t["vx"] > 0) & (t["vx"] > (0 if err is None else err))] if log else t
        xerr = _err(sel, "vx")
        if log and xerr is not None:
            xerr = _log_err(sel["vx"].to_numpy(float), xerr)
        ax.errorbar(sel["vx"], sel["y"], xerr=xerr, fmt="-", lw=1.2,
                    elinewidth=0.6, color=color, label=s.label)  # fmt: skip
        creep = (s.analysis.get("fits") or {}).get("creep") or {}
        if not log:
            continue
        if not creep.get("ok"):
            _note(notes, f"velocity: {s.name}: no creep fit ({creep.get('reason', 'none')})")
            continue
        lo, hi = creep["window"]
        y = np.linspace(lo, hi, 50)
        v = creep["v0"]["value"] * np.exp((y - creep["y_ref"]["value"]) / creep["lambda"]["value"])
        ax.plot(v, y, "--", lw=1.5, color=color)
    if log:
        ax.set_xscale("log")
        low, high = _positive_range(ax)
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
    window = s.analysis.get("creep_window")
    mask = fits.dense_flow_mask(t["y"], t[s.phi_column], phi0, tuple(window) if window else None)
    mask &= (t["y"] <= y0).to_numpy() & (t["inertial_number"] > 0).to_numpy()
    return t[mask]


def plot_mu_of_i(
    series: Sequence[ProfileSeries], ax: Axes | None = None, notes: list[str] | None = None
) -> Axes:
    """mu vs I of the dense-flow points per angle (error bars), and each angle's fitted
    mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) over its range of I."""
    ax = _new_axes(ax)
    for s, color in zip(series, _colors(len(series)), strict=True):
        dense = dense_flow_points(s)
        if dense is None or dense.empty:
            _note(notes, f"mu(I): {s.name}: no dense-flow points")
            continue
        i_err = _err(dense, "inertial_number")
        if i_err is not None:
            i_err = _log_err(dense["inertial_number"].to_numpy(float), i_err)
        ax.errorbar(dense["inertial_number"], dense["mu"], yerr=_err(dense, "mu"),
                    xerr=i_err, fmt="o", ms=3, elinewidth=0.6, color=color,
                    label=s.label)  # fmt: skip
        mu_s, mu_2, i0 = s.value("mu_s"), s.value("mu_2"), s.value("I0")
        if None in (mu_s, mu_2, i0):
            _note(notes, f"mu(I): {s.name}: no mu(I) fit ({_reason(s, 'mu_s')})")
            continue
        i = np.geomspace(dense["inertial_number"].min(), dense["inertial_number"].max(), 100)
        ax.plot(i, fits.mu_of_i(i, mu_s, mu_2, i0), "--", lw=1, color=color)
    ax.set_xscale("log")
    ax.set_xlabel(LABELS["I"])
    ax.set_ylabel(LABELS["mu"])
    return ax


def plot_lambda_vs_h(
    combined: pd.DataFrame,
    relations: pd.DataFrame,
    axes_names: Sequence[str],
    fixed: str,
    ax: Axes | None = None,
    notes: list[str] | None = None,
) -> Axes:
    """lambda vs h of the flowing points (replicas combined) with the affine fits
    lambda = slope h + intercept, one series per friction pair sharing the value of
    ``fixed`` (material.mu_g or material.mu_w) that has the most pairs."""
    ax = _new_axes(ax)
    other = MU_W if fixed == MU_G else MU_G
    groups = list(sw.relation_groups(combined, axes_names))
    if not groups:
        _note(notes, "lambda vs h: no points")
        return ax
    counts: dict[float, int] = {}
    for params, _ in groups:
        counts[params[fixed]] = counts.get(params[fixed], 0) + 1
    value = max(counts, key=lambda v: (counts[v], -v))
    chosen = [(p, part) for p, part in groups if p[fixed] == value]
    for (params, part), color in zip(chosen, _colors(len(chosen)), strict=True):
        flowing = part[(part["status"] == "done") & np.isfinite(part["h"])
                       & np.isfinite(part["lambda"])]  # fmt: skip
        label = f"{SHORT[other]} = {params[other]:g}"
        if flowing.empty:
            _note(notes, f"lambda vs h: {label}: no flowing point with both h and lambda")
            continue
        rel = _relation(relations, "lambda_vs_h", params)
        if rel is None or not np.isfinite(rel.get("slope", math.nan)):
            why = rel.get("reason") if rel else "no relation row"
            _note(notes, f"lambda vs h: {label}: no affine fit ({why})")
        plot_line_relation(flowing, "h", "lambda", rel, ax=ax, xerr="h", color=color,
                           label=label)  # fmt: skip
    ax.set_title(f"{SHORT[fixed]} = {value:g}", fontsize="medium")
    ax.set_xlabel(LABELS["h"])
    ax.set_ylabel(LABELS["lambda"])
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", frameon=False)
    return ax


# ---------------------------------------------------------------------- from a sweep dir
def _note(notes: list[str] | None, text: str) -> None:
    if notes is not None:
        notes.append(text)


def _reason(s: ProfileSeries, name: str) -> str:
    return (s.analysis.get(name) or {}).get("reason") or "no value"


def _relation(relations: pd.DataFrame, name: str, params: dict[str, Any]) -> dict | None:
    if relations.empty:
        return None
    sel = relations["relation"] == name
    for key, value in params.items():
        if key in relations:
            col = relations[key]
            sel &= (col == value) | (col.isna() & pd.isna(value))
    rows = relations[sel]
    return None if rows.empty else rows.iloc[0].to_dict()


def load_series(out: Path, results: pd.DataFrame, group_rows: pd.DataFrame) -> list[ProfileSeries]:
    """For each angle of a group: the first finished replica that has profiles.csv."""
    series = []
    for theta in sorted(group_rows[sw.THETA].unique()):
        rows = group_rows[group_rows[sw.THETA] == theta].sort_values("replica")
        for _, row in rows.iterrows():
            path = out / row["dir"]
            if row["status"] not in sw.FINISHED_OK or not (path / "profiles.csv").exists():
                continue
            analysis = rundir.read_json(path / "analysis.json") or {}
            status = "" if row["status"] == "done" else f" ({row['status']})"
            label = f"$\\theta = {theta:g}^\\circ${status}"
            table = pd.read_csv(path / "profiles.csv")
            series.append(ProfileSeries(label, f"theta={theta:g}", float(theta), table, analysis))
            break
    return series


def _suffix(params: dict[str, Any], varying: Sequence[str]) -> str:
    parts = [f"{SHORT.get(k, k.split('.')[-1])}{params[k]:g}" for k in varying]
    return ("_" + "_".join(parts)) if parts else ""


def _title(params: dict[str, Any], keys: Sequence[str]) -> str:
    return ", ".join(f"{SHORT.get(k, k.split('.')[-1])} = {params[k]:g}" for k in keys)


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return pd.DataFrame()


def _label_inset(inset: Axes, xlabel: str, ylabel: str) -> None:
    inset.set_xlabel(xlabel, fontsize="small")
    inset.set_ylabel(ylabel, fontsize="small")
    inset.tick_params(labelsize="x-small")


def _save(fig: Figure, folder: Path, name: str) -> list[Path]:
    paths = [folder / f"{name}.png", folder / f"{name}.pdf"]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    return paths


def plot_sweep(out: str | Path) -> tuple[list[Path], list[str]]:
    """Draw every figure of the sweep in ``out`` from its stored results (results.csv,
    results_combined.csv, relations.csv and each point's profiles.csv/analysis.json)
    into out/figures/; returns (files written, notes on what was left out)."""
    out = Path(out)
    if not (out / sw.RESULTS_CSV).exists():
        raise ConfigError("SWEEP_DIR", str(out), "holds no results.csv (run the sweep first)")
    axes_names = sw.read_index(out).get("axes", [])
    results = pd.read_csv(out / sw.RESULTS_CSV)
    combined = _read_csv(out / sw.COMBINED_CSV)
    relations = _read_csv(out / sw.RELATIONS_CSV)
    folder = out / FIGURES
    folder.mkdir(exist_ok=True)
    notes: list[str] = []
    written: list[Path] = []
    group_keys = [c for c in sw.parameter_columns(axes_names) if c not in (sw.THETA, sw.SEED)]
    varying = [k for k in group_keys if combined[k].nunique(dropna=False) > 1]
    for params, part in sw.relation_groups(results, axes_names):
        series = load_series(out, results, part)
        tag, title = _suffix(params, varying), _title(params, [MU_G, MU_W])
        if not series:
            notes.append(f"{title}: no finished point with profiles: no profile figures")
            continue
        rel = _relation(relations, "l_nu_vs_tan_theta", params)
        comb = rows_with(combined, params)
        written += _profile_figures(folder, tag, title, series, comb, rel, notes)
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    plot_lambda_vs_h(combined, relations, axes_names, MU_G, ax=left, notes=notes)
    plot_lambda_vs_h(combined, relations, axes_names, MU_W, ax=right, notes=notes)
    written += _save(fig, folder, "lambda_vs_h")
    text = "\n".join(notes) + ("\n" if notes else "")
    rundir.atomic_write_text(folder / NOTES, text or "every series was drawn\n")
    return written, notes


def rows_with(table: pd.DataFrame, params: dict[str, Any]) -> pd.DataFrame:
    """The rows of ``table`` with these parameter values."""
    sel = np.ones(len(table), dtype=bool)
    for key, value in params.items():
        col = table[key]
        sel &= ((col == value) | (col.isna() & pd.isna(value))).to_numpy()
    return table[sel]


def _profile_figures(
    folder: Path,
    tag: str,
    title: str,
    series: list[ProfileSeries],
    combined: pd.DataFrame,
    relation: dict | None,
    notes: list[str],
) -> list[Path]:
    written = []
    # Solid fraction with l_nu vs tan(theta) inset.
    ax = plot_solid_fraction(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    inset = ax.inset_axes([0.14, 0.12, 0.4, 0.4])  # below the surface, left of the bulk
    points = combined[np.isfinite(combined["l_nu"])].copy()
    points["tan_theta"] = np.tan(np.radians(points[sw.THETA].astype(float)))
    if relation is None or not np.isfinite(relation.get("slope", math.nan)):
        why = relation.get("reason") if relation else "no relation row"
        notes.append(f"l_nu vs tan(theta), {title}: no line fit ({why})")
    plot_line_relation(points, "tan_theta", "l_nu", relation, ax=inset)
    _label_inset(inset, LABELS["tan"], LABELS["l_nu"])
    written += _save(ax.figure, folder, f"solid_fraction{tag}")
    # Velocity, semi-log with a linear inset.
    ax = plot_velocity(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="lower right", fontsize="small", frameon=False)
    inset = ax.inset_axes([0.08, 0.55, 0.35, 0.4])
    plot_velocity(series, ax=inset, log=False)
    _label_inset(inset, LABELS["vx"], LABELS["y"])
    written += _save(ax.figure, folder, f"velocity{tag}")
    # mu(I).
    ax = plot_mu_of_i(series, notes=notes)
    ax.set_title(title, fontsize="medium")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", frameon=False)
    written += _save(ax.figure, folder, f"mu_of_i{tag}")
    return written
