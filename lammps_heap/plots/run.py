"""The pictures of one run, drawn from its run directory (``lammps-heap plot RUN_DIR``,
and by ``lammps-heap run`` when a run finishes).

In RUN_DIR, PNG and PDF:

- profiles: phi(y) with the tanh fit, V_x(y) in semi-log axes with the creep fit over its
  window (and the displacement velocity where there is one), mu against I with mu(I);
- time_series: the monitored series against time (kinetic energy of the mobile grains,
  flow rate, creep velocity) with the tilt, the detected steady start and the averaging
  window marked;
- snapshot: the pile at its last snapshot, each grain a disc of its own diameter in the
  mid-plane, coloured by V_x on a log scale (slower than the scale's floor, or moving
  backwards: grey), the glued bed in black, the free surface y0 dashed.

Each picture has a drawing function that takes its axes (:func:`plot_run_profiles`,
:func:`plot_time_series`, :func:`plot_snapshot`) and :func:`plot_run` writes all three.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection
from matplotlib.colors import LogNorm

from lammps_heap import rundir
from lammps_heap.analysis import ANALYSIS, Analysis, analyze_run_dir
from lammps_heap.config import load_config
from lammps_heap.errors import LammpsHeapError
from lammps_heap.outputs import iter_dump
from lammps_heap.plots.common import LABELS, new_axes, new_figure, note, save
from lammps_heap.plots.profiles import (
    ProfileSeries,
    plot_mu_of_i,
    plot_solid_fraction,
    plot_velocity,
)
from lammps_heap.rundir import RunSummary

logger = logging.getLogger(__name__)

RUN_FIGURES, FIGURE_FILES = rundir.RUN_FIGURES, rundir.FIGURE_FILES
# The series of monitor.csv drawn, with their labels (docs, "The run directory").
SERIES = (
    ("ke_mobile", r"$E_k$ of the mobile grains / $mgd$"),
    ("flow_rate", r"flow rate $\sum m v_x / L$ / $m\sqrt{g/d}$"),
    ("vx_creep", r"$V_x$, lowest third / $\sqrt{gd}$"),
)
BED_TYPE = 2  # the atom type of the glued bed (templates/heap.lmp.j2)
LOG_DECADES = 5  # the snapshot's colour scale spans this many decades below the fastest grain


@dataclass(frozen=True)
class RunFigures:
    """What :func:`plot_run` drew: the files written and what it left out (and why)."""

    files: tuple[Path, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)


# ---------------------------------------------------------------------- drawing
# The lambda readings drawn on the profiles, with their colours and plain-words labels.
READING_STYLES = (
    ("lambda_below_h", "creep_below_h", "tab:red", "below h (the paper's)"),
    ("lambda_top", "creep_top", "tab:green", "top two decades"),
    ("lambda", "creep", "tab:purple", "longest run"),
)


def plot_run_profiles(
    analysis: Analysis,
    axes: Sequence[Axes] | None = None,
    notes: list[str] | None = None,
    label: str | None = None,
) -> list[Axes]:
    """phi(y), V_x(y) (semi-log) and mu(I) of one run with their fits, and below them
    the local decay length of V_x against (y0 - y)/h and against (y0 - y)/h_v, and V_x
    with every lambda reading's fit, each reading's window marked; on six axes (a new
    2 x 3 figure when None). ``label`` names the run in the legends."""
    if axes is None:
        axes = list(new_figure((14, 9)).subplots(2, 3).ravel())
    a, b, c = axes[:3]
    series = [ProfileSeries.of(analysis, label=label or "time average")]
    plot_solid_fraction(series, ax=a, notes=notes)
    plot_velocity(series, ax=b, notes=notes)
    table = analysis.profiles
    if "vx_disp" in table:
        good = (table["vx_disp"] > 0) & np.isfinite(table["vx_disp"])
        b.plot(table["vx_disp"][good], table["y"][good], ".", ms=3, color="tab:orange",
               label="from displacements")  # fmt: skip
    if analysis.creep.ok and analysis.creep.window is not None:
        for y in analysis.creep.window:
            b.axhline(y, color="grey", lw=0.5, ls=":")
    if b.get_legend_handles_labels()[0]:
        b.legend(loc="lower right", fontsize="small", frameon=False)
    plot_mu_of_i(series, ax=c, notes=notes)
    _mu_depths(analysis, series[0], c)
    a.set_title(_title(analysis, "phi0", "h", r"\phi_0", "h"), fontsize="medium")
    b.set_title(
        _title(analysis, "lambda", "h_velocity", r"\lambda_{longest}", "h_v"), fontsize="medium"
    )
    c.set_title(_title(analysis, "mu_s", "I0", r"\mu_s", "I_0"), fontsize="medium")
    if len(axes) >= 6:
        d, e, f = axes[3:6]
        for ax, scale, name in ((d, "h", "h"), (e, "h_velocity", "h_v")):
            plot_decay_length(analysis, scale, name, ax=ax, notes=notes)
        plot_readings(analysis, ax=f)
    return list(axes)


def _mu_depths(analysis: Analysis, series: ProfileSeries, ax: Axes) -> None:
    """The depth y each mu(I) point comes from, as its colour (a colour bar beside)."""
    from lammps_heap.plots.profiles import dense_flow_points

    dense = dense_flow_points(series)
    if dense is None or dense.empty:
        return
    dots = ax.scatter(dense["inertial_number"], dense["mu"], c=dense["y"], s=14,
                      cmap="viridis", zorder=3)  # fmt: skip
    bar = ax.figure.colorbar(dots, ax=ax, pad=0.01)
    bar.set_label(LABELS["y"] + " of the point")


def plot_decay_length(
    analysis: Analysis,
    scale: str = "h",
    scale_label: str = "h",
    ax: Axes | None = None,
    notes: list[str] | None = None,
) -> Axes:
    """The local decay length ell = 1/(d ln V_x/dy) (profiles.csv decay_length) against
    (y0 - y)/``scale`` (h by the tanh fit, or h_velocity), with each lambda reading's
    window shaded and its lambda drawn across it."""
    ax = new_axes(ax)
    t = analysis.profiles
    y0, depth = analysis.estimate("y0"), analysis.estimate(scale)
    if y0 is None or depth is None or not depth.value > 0 or "decay_length" not in t:
        note(notes, f"decay length against (y0 - y)/{scale_label}: no y0, {scale_label} or "
             "decay length")  # fmt: skip
        return ax
    x = (y0.value - t["y"]) / depth.value
    good = np.isfinite(t["decay_length"]) & (x > 0)
    ax.errorbar(x[good], t["decay_length"][good], yerr=t["decay_length_err"][good], fmt=".",
                ms=3, elinewidth=0.5, color="k", label="local decay length")  # fmt: skip
    for name, fit_name, color, words in READING_STYLES:
        fit, est = analysis.fit(fit_name), analysis.estimate(name)
        if fit is None or est is None or fit.window is None:
            continue
        lo, hi = sorted((y0.value - w) / depth.value for w in fit.window)
        ax.axvspan(lo, hi, color=color, alpha=0.12)
        ax.plot([lo, hi], [est.value, est.value], "-", lw=2, color=color,
                label=f"$\\lambda$ {words}: {est.value:.3g} d")  # fmt: skip
    ax.set_xlabel(f"$(y_0 - y)/{scale_label}$")
    ax.set_ylabel(r"$-1/(d \ln V_x/dy)$ / $d$")
    finite = t["decay_length"][good]
    if len(finite):
        ax.set_ylim(0, min(float(finite.quantile(0.95)) * 1.5, 60.0))
    ax.legend(fontsize="x-small", frameon=False)
    return ax


def plot_readings(analysis: Analysis, ax: Axes | None = None) -> Axes:
    """V_x(y) in semi-log axes with the fit of every lambda reading over its window."""
    ax = new_axes(ax)
    t = analysis.profiles
    sel = t[(t["vx"] > 0) & (t["vx"] > t.get("vx_err", 0))]
    ax.plot(sel["vx"], sel["y"], "-", lw=1, color="k", label="time average")
    for _name, fit_name, color, words in READING_STYLES:
        fit = analysis.fit(fit_name)
        if fit is None or not fit.ok or fit.window is None:
            continue
        y = np.linspace(*fit.window, 50)
        v = fit["v0"].value * np.exp((y - fit["y_ref"].value) / fit["lambda"].value)
        ax.plot(v, y, "--", lw=2, color=color, label=f"{words}: {fit['lambda'].value:.3g} d")
    ax.set_xscale("log")
    ax.set_xlabel(LABELS["vx"])
    ax.set_ylabel(LABELS["y"])
    ax.set_title("the lambda readings", fontsize="medium")
    ax.legend(fontsize="x-small", frameon=False, loc="lower right")
    return ax


def _title(analysis: Analysis, first: str, second: str, tex1: str, tex2: str) -> str:
    parts = []
    for name, tex in ((first, tex1), (second, tex2)):
        est = analysis.estimate(name)
        if est is None:
            parts.append(f"${tex}$: no fit")
        elif math.isfinite(est.stderr):
            parts.append(f"${tex} = {est.value:.3g} \\pm {est.stderr:.2g}$")
        else:
            parts.append(f"${tex} = {est.value:.3g}$")
    return ", ".join(parts)


def plot_time_series(
    monitor: pd.DataFrame,
    summary: RunSummary | None = None,
    axes: Sequence[Axes] | None = None,
    steady_start: int | None = None,
    timestep: float | None = None,
) -> list[Axes]:
    """The monitored series (monitor.csv) against time, one per axes (a new figure of
    stacked axes when None), with the tilt (dotted), the detected steady start (dashed)
    and the averaging window (shaded) of ``summary``."""
    if axes is None:
        fig = new_figure((8, 7))
        axes = list(fig.subplots(len(SERIES), 1, sharex=True))
    steps = summary.steps if summary is not None else None
    dt = timestep or (steps.timestep if steps is not None else None)
    if dt is None or not math.isfinite(dt):
        dt = float(monitor["time"].iloc[-1] / monitor["step"].iloc[-1]) if len(monitor) else 1.0
    if steady_start is None and summary is not None and summary.steady is not None:
        steady_start = summary.steady.start_step
    t = monitor["step"].to_numpy(float) * dt
    for ax, (name, label) in zip(axes, SERIES, strict=False):
        if name in monitor:
            ax.plot(t, monitor[name], "-", lw=0.8, color="k")
        ax.set_ylabel(label, fontsize="small")
        if steps is not None and steps.tilt is not None:
            ax.axvline(steps.tilt * dt, color="grey", ls=":", lw=1, label="tilt")
        if steady_start is not None:
            ax.axvline(steady_start * dt, color="tab:blue", ls="--", lw=1,
                       label="steady from")  # fmt: skip
        window = summary.averaging_window if summary is not None else None
        if window is not None:
            ax.axvspan(window[0] * dt, window[1] * dt, color="tab:orange", alpha=0.2,
                       label="averaging window")  # fmt: skip
    axes[-1].set_xlabel(LABELS["t"])
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize="small", frameon=False, loc="best")
    if summary is not None:
        axes[0].set_title(f"{summary.status}: {summary.message}"[:110], fontsize="small")
    return list(axes)


def plot_snapshot(
    frame: pd.DataFrame,
    length: float,
    ax: Axes | None = None,
    y_surface: float | None = None,
    decades: float = LOG_DECADES,
) -> Axes:
    """The pile in the mid-plane (x along the flow, y up): each grain a disc of its own
    diameter, coloured by V_x on a log scale spanning ``decades`` below the fastest
    grain (slower or backwards: grey); the bed (atom type 2) black; the free surface
    ``y_surface`` dashed. ``frame`` is one snapshot (columns x, y, radius, vx, type)."""
    x = np.mod(frame["x"].to_numpy(float), length)
    y = frame["y"].to_numpy(float)
    diameter = 2 * frame["radius"].to_numpy(float)
    vx = frame["vx"].to_numpy(float)
    bed = frame["type"].to_numpy() == BED_TYPE if "type" in frame else np.zeros(len(x), bool)
    # periodic along x: a grain across an end is drawn at both ends
    left, right = x < diameter / 2, x > length - diameter / 2
    x = np.concatenate([x, x[left] + length, x[right] - length])
    y, diameter, vx, bed = (np.concatenate([a, a[left], a[right]]) for a in (y, diameter, vx, bed))
    top = float((y + diameter / 2).max()) if len(y) else 1.0
    ax = new_axes(ax, (8.0, max(3.0, 6.0 * (top + 1.0) / length + 1.2)))
    fastest = float(vx[~bed].max()) if (~bed).any() else 0.0
    vmax = fastest if fastest > 0 else 1.0
    vmin = vmax * 10.0**-decades
    norm = LogNorm(vmin=vmin, vmax=vmax)
    cmap = _cmap()
    moving = ~bed
    discs = EllipseCollection(
        diameter[moving], diameter[moving], np.zeros(moving.sum()), units="xy",
        offsets=np.column_stack([x[moving], y[moving]]), offset_transform=ax.transData,
        cmap=cmap, norm=norm, edgecolors="none",
    )  # fmt: skip
    discs.set_array(np.where(vx[moving] > 0, vx[moving], vmin * 0.5))
    ax.add_collection(discs)
    if bed.any():
        ax.add_collection(EllipseCollection(
            diameter[bed], diameter[bed], np.zeros(bed.sum()), units="xy",
            offsets=np.column_stack([x[bed], y[bed]]), offset_transform=ax.transData,
            facecolors="k", edgecolors="none",
        ))  # fmt: skip
    if y_surface is not None and math.isfinite(y_surface):
        ax.axhline(y_surface, color="tab:red", ls="--", lw=1, label="free surface $y_0$")
        ax.legend(loc="upper right", fontsize="small", frameon=True)
    ax.set_xlim(0, length)
    ax.set_ylim(0, top + 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel(LABELS["x"])
    ax.set_ylabel(LABELS["y"])
    colorbar = ax.figure.colorbar(discs, ax=ax, extend="min", shrink=0.8)
    colorbar.set_label(LABELS["vx"] + " (grey: slower, or backwards)")
    return ax


def _cmap():
    from matplotlib import colormaps

    return colormaps["plasma"].with_extremes(under="0.75")


# ---------------------------------------------------------------------- from a run dir
def _analysis(run_dir: Path, notes: list[str]) -> Analysis | None:
    """The run's analysis: recomputed (and written, as ``analyze`` does) when it is
    missing or older than summary.json and the raw profiles are there; else as stored."""
    stored, summary = run_dir / ANALYSIS, run_dir / rundir.SUMMARY
    fresh = stored.exists() and (
        not summary.exists() or stored.stat().st_mtime >= summary.stat().st_mtime
    )
    if not fresh and (run_dir / rundir.PROFILES).exists():
        try:
            result = analyze_run_dir(run_dir)
        except (LammpsHeapError, ValueError, KeyError) as exc:
            note(notes, f"profiles: the run cannot be analysed ({exc})")
            return None
        result.save(run_dir)
        return result
    try:
        return Analysis.load(run_dir)
    except LammpsHeapError as exc:
        note(notes, f"profiles: {exc}")
        return None


def last_snapshot(run_dir: Path) -> tuple[int, pd.DataFrame] | None:
    """(step, grains) of the run's last snapshot: final.dump, else the last frame of
    grains.dump or of its archive (raw/grains.dump.xz, a committed point); None without
    any."""
    from lammps_heap.rundir import raw

    with raw.raw_files(run_dir) as files:
        for path in (run_dir / rundir.FINAL_DUMP, files[rundir.SNAPSHOTS]):
            if path is not None and path.exists():
                last = None
                for last in iter_dump(path):  # noqa: B007 - the last frame is wanted
                    pass
                if last is not None:
                    return last
    return None


def plot_run(run_dir: str | Path) -> RunFigures:
    """Draw the three pictures of a run (module doc) into ``run_dir`` as PNG and PDF;
    what cannot be drawn (no profiles, no monitored series, no snapshot) is left out and
    said in ``notes``."""
    run_dir = Path(run_dir)
    notes: list[str] = []
    written: list[Path] = []
    try:
        summary: RunSummary | None = RunSummary.load(run_dir)
    except LammpsHeapError as exc:
        summary = None
        note(notes, f"summary: {exc}")
    try:
        config = load_config(run_dir / rundir.CONFIG)
    except LammpsHeapError:
        config = None
    label = rf"$\theta = {config.protocol.theta:g}^\circ$" if config is not None else None
    analysis = _analysis(run_dir, notes)
    if analysis is not None:
        axes = plot_run_profiles(analysis, notes=notes, label=label)
        written += save(axes[0].figure, run_dir, "profiles")
    monitor, _ = rundir.read_monitor(run_dir / rundir.MONITOR)
    if monitor:
        steady = rundir.read_json(run_dir / rundir.STEADY) or {}
        start = steady.get("start_step") if steady.get("status") == "steady" else None
        axes = plot_time_series(pd.DataFrame(monitor), summary, steady_start=start)
        written += save(axes[0].figure, run_dir, "time_series")
    else:
        note(notes, "time series: no monitor.csv")
    snapshot = last_snapshot(run_dir)
    if snapshot is None:
        note(notes, "snapshot: no final.dump, grains.dump or raw/grains.dump.xz")
    else:
        step, frame = snapshot
        length = (
            config.geometry.length
            if config is not None
            else float((frame["x"] + frame["radius"]).max())
        )  # no configuration: the box is as wide as the grains go
        y0 = analysis.value("y0") if analysis is not None else None
        ax = plot_snapshot(frame, length, y_surface=y0)
        ax.set_title(f"step {step}", fontsize="medium")
        written += save(ax.figure, run_dir, "snapshot")
    for text in notes:
        logger.info("%s: figure note: %s", run_dir, text)
    return RunFigures(tuple(written), tuple(notes))
