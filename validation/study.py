"""The validation study (issue: the paper's Figure 4): every point of the committed sweep
stores in one table, the relations across points and the paper's figures.

    python validation/study.py [STORE ...] [--out validation/results/study]

STORE: sweep store directories (default: every validation/store/*/ with an index.json).
Reads each finished point's point.json, config.toml, summary.json, analysis.json,
profiles.csv and monitor.csv (the small files the stores commit); runs nothing.

Writes into --out:
  points.csv     one row per point: parameters, status, h (tanh) and h_v (velocity),
                 lambda with its statistical and window (systematic) errors, phi0, y0,
                 the flow rate over the averaging window, the granular temperature at the
                 free surface, the steady start, drift of lambda, cost
  relations.csv  per friction pair and reading: lambda vs h and lambda vs h_v (affine,
                 weighted by lambda's statistical error, and by it and the window
                 systematic in quadrature; errors scaled by sqrt(chi2/dof) where that
                 exceeds 1), l_nu vs tan(theta)
  figures/       fig2_solid_fraction_* (phi vs y - y0, l_nu vs tan theta inset),
                 fig3_velocity_* (V_x semi-log and linear vs y - y0), fig4a_lambda_vs_h,
                 fig4b_lambda_vs_h, mu_of_i_* (Fig. 5), thickness_vs_theta,
                 profiles_* (phi, V_x and the local decay length against y)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lammps_heap import plots
from lammps_heap.analysis import fits

HERE = Path(__file__).resolve().parent
FLOWING = ("done",)


def _value(doc: dict, key: str) -> tuple[float, float]:
    entry = doc.get(key) or {}
    v, e = entry.get("value"), entry.get("stderr")
    return (math.nan if v is None else float(v)), (math.nan if e is None else float(e))


def point_row(path: Path) -> dict | None:
    """One point's row, or None when the directory holds no configuration."""
    if not (path / "config.toml").exists():
        return None
    config = tomllib.loads((path / "config.toml").read_text())
    summary = _json(path / "summary.json")
    doc = _json(path / "analysis.json")
    row: dict = {
        "store": path.parent.parent.name,
        "hash": path.name,
        "theta": config["protocol"]["theta"],
        "mu_g": config["material"]["mu_g"],
        "mu_w": config["material"]["mu_w"],
        "gap": config["geometry"]["gap"],
        "d_max": config["grains"]["d_max"],
        "count": config["grains"]["count"],
        "mass_model": config["material"]["mass_model"],
        "kernel": config["material"].get("kernel", "granular"),
        "seed": config["protocol"]["seed"],
        "reading": reading(_json(path / "point.json")),
        "status": summary.get("status", "pending"),
    }
    for key in ("phi0", "y0", "l_nu", "h", "lambda", "h_velocity", "mu_s", "mu_2", "I0",
                "lambda_displacement"):  # fmt: skip
        row[key], row[f"{key}_err"] = _value(doc, key)
    row["lambda_sys"] = doc.get("lambda_systematic") or math.nan
    row["lambda_displacement_sys"] = doc.get("lambda_displacement_systematic") or math.nan
    disp_window = doc.get("creep_displacement_window") or [math.nan, math.nan]
    row["creep_disp_lo"], row["creep_disp_hi"] = disp_window
    window = doc.get("creep_window") or [math.nan, math.nan]
    row["creep_lo"], row["creep_hi"] = window
    drift = [(_value(p, "lambda")[0]) for p in doc.get("drift") or []]
    row["lambda_drift"] = ";".join(f"{v:.3g}" for v in drift)
    steps = summary.get("steps") or {}
    averaging = steps.get("averaging_window")
    row["tilt_step"] = steps.get("tilt")
    row["window_start"], row["window_end"] = averaging or (math.nan, math.nan)
    row["steady_start"] = (summary.get("steady") or {}).get("start_step")
    row["rms_speed"] = (summary.get("steady") or {}).get("rms_speed", math.nan)
    row["bed_grains"] = (summary.get("bed") or {}).get("grains")
    row["bed_largest_gap"] = (summary.get("bed") or {}).get("largest_gap")
    timings = summary.get("timings") or {}
    row["wall_time_h"] = timings.get("wall_time_s", math.nan) / 3600
    row["core_h"] = _core_hours(path / "run.log")
    row["steps_per_s"] = timings.get("steps_per_s", math.nan)
    row["flow_rate"], row["flow_rate_err"] = _flow_rate(path / "monitor.csv", averaging)
    profiles = pd.read_csv(path / "profiles.csv") if (path / "profiles.csv").exists() else None
    row["surface_temperature"] = _surface_temperature(profiles, row["y0"])
    row["dilation_width"] = _dilation_width(profiles, row["phi0"], doc)
    row["creep_reaches_bed"] = _creep_reaches_bed(profiles, row["y0"])
    # lambda over the top two decades of creep: the package's lambda_top (analysis.json)
    row["lambda_upper"], row["lambda_upper_err"] = _value(doc, "lambda_top")
    row["creep_upper_lo"], row["creep_upper_hi"] = doc.get("creep_top_window") or [math.nan] * 2
    return row


def _core_hours(run_log: Path) -> float:
    """What the point cost in all its processes (one core each), from run.log: the timed
    stages ("stage S: N steps in T s"), plus, for a stage cut by an interruption
    ("stage S: from step A" ... "resumed at step B"), its B - A steps at the point's mean
    speed (the time after the last checkpoint is lost and not counted)."""
    if not run_log.exists():
        return math.nan
    seconds, steps, lost = 0.0, 0, 0
    started: int | None = None
    for line in run_log.read_text().splitlines():
        words = line.split()
        if "steps in" in line and words[2] == "stage":
            n, t = int(words[4]), float(words[7])
            seconds, steps, started = seconds + t, steps + n, None
        elif len(words) > 6 and words[2] == "stage" and words[4] == "from":
            started = int(words[6].rstrip(","))
        elif len(words) > 5 and words[2] == "resumed" and started is not None:
            lost += int(words[5]) - started
            started = None
    if not steps:
        return math.nan
    return (seconds + lost * seconds / steps) / 3600


BED_CHECK_HEIGHT = 5.0  # d above the floor
BED_CHECK_FRACTION = 1e-4  # of V_x at the free surface: two decades below the creep top


def _creep_reaches_bed(t: pd.DataFrame | None, y0: float) -> bool | None:
    """True when V_x 5 d above the floor is still above 1e-4 of its surface value: the
    creep has not decayed before the bed, whose rigid rows then set its lower part (the
    pile is too shallow for this flow)."""
    if t is None or not math.isfinite(y0):
        return None
    near_bed = float(np.interp(BED_CHECK_HEIGHT, t["y"], t["vx"]))
    return bool(near_bed > BED_CHECK_FRACTION * float(np.interp(y0, t["y"], t["vx"])))


# What a ladder varies: a point whose sweep also varies anything else is a test of a
# reading of the paper (readings-68.toml), not a ladder point.
LADDER_AXES = ("protocol.theta", "material.mu_g", "material.mu_w")


def reading(point: dict) -> str:
    """'default' for a ladder point, else the sweep values that make it a test of a
    reading (from the store's point.json, e.g. 'gap 1.5' or 'mass_model constant_density')."""
    values = point.get("values") or {}
    changed = [
        f"{key.split('.')[-1]} {value:g}" if isinstance(value, int | float)
        else f"{key.split('.')[-1]} {value}"
        for key, value in values.items() if key not in LADDER_AXES
    ]  # fmt: skip
    return ", ".join(changed) or "default"


def _dilation_width(t: pd.DataFrame | None, phi0: float, doc: dict) -> float:
    """y(phi = 0.1 phi0) - y(phi = 0.9 phi0) at the free surface, in d: how thick the
    band is where the solid fraction drops (the tanh fit gives 2.2 l_nu for it)."""
    if t is None or not math.isfinite(phi0):
        return math.nan
    column = doc.get("phi_column") or "phi_projected"
    if column not in t:
        return math.nan
    y, phi = t["y"].to_numpy(), t[column].to_numpy()
    smooth = np.convolve(phi, np.ones(4) / 4, mode="same")  # 2 d: the grain layering
    dense = np.nonzero(smooth >= 0.9 * phi0)[0]
    if not len(dense):
        return math.nan
    top = dense.max()
    above = np.nonzero((smooth < 0.1 * phi0) & (np.arange(len(y)) > top))[0]
    return float(y[above.min()] - y[top]) if len(above) else math.nan


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _flow_rate(path: Path, window) -> tuple[float, float]:
    """Mean flow rate sum(m v_x)/L over the averaging window, m sqrt(g/d), with the error
    of the mean from pymbar's statistical inefficiency."""
    if not path.exists() or not window:
        return math.nan, math.nan
    from lammps_heap.analysis.stats import mean_and_error

    m = pd.read_csv(path)
    q = m["flow_rate"][(m["step"] > window[0]) & (m["step"] <= window[1])].to_numpy()
    if len(q) < 4:
        return math.nan, math.nan
    mean, err = mean_and_error(q[:, None])
    return float(mean[0]), float(err[0])


def _surface_temperature(t: pd.DataFrame | None, y0: float) -> float:
    """Granular temperature (1/3 of the mean square velocity fluctuation, g d) at the
    free surface y0 (interpolated between bins)."""
    if t is None or not math.isfinite(y0) or "temperature" not in t:
        return math.nan
    return float(np.interp(y0, t["y"], t["temperature"]))


def collect(stores: list[Path]) -> pd.DataFrame:
    rows = []
    for store in stores:
        for path in sorted((store / "points").glob("*")):
            row = point_row(path)
            if row is not None:
                rows.append(row)
    table = pd.DataFrame(rows)
    return table.sort_values(["mu_g", "mu_w", "gap", "theta"]).reset_index(drop=True)


def relations(table: pd.DataFrame) -> pd.DataFrame:
    """Affine fits per friction pair and reading over the flowing points.

    Each lambda relation is fitted twice (column ``weights``): with lambda's statistical
    error alone, and with its statistical error and window systematic in quadrature.
    Where the points scatter more than their errors allow (chi2/dof > 1) the slope and
    intercept errors are scaled by sqrt(chi2/dof) (the Birge ratio, column
    ``error_scale``), so a line never claims more precision than its own scatter.
    """
    rows = []
    flowing = table[table["status"].isin(FLOWING)]
    flowing = flowing.assign(
        tan_theta=np.tan(np.radians(flowing["theta"])),
        lambda_total=np.hypot(flowing["lambda_err"], flowing["lambda_sys"].fillna(0)),
        lambda_displacement_total=np.hypot(flowing["lambda_displacement_err"],
                                           flowing["lambda_displacement_sys"].fillna(0)),
    )  # fmt: skip
    fits_to_make = []
    for total in (False, True):
        t = "_total" if total else "_err"
        weights = "statistical+window" if total else "statistical"
        fits_to_make += [
            ("lambda_vs_h", "h", "lambda", "lambda" + t, weights),
            ("lambda_vs_h_velocity", "h_velocity", "lambda", "lambda" + t, weights),
            ("lambda_displacement_vs_h", "h", "lambda_displacement",
             "lambda_displacement" + t, weights),
        ]  # fmt: skip
    fits_to_make += [
        ("lambda_upper_vs_h", "h", "lambda_upper", "lambda_upper_err", "statistical"),
        ("lambda_upper_vs_h_velocity", "h_velocity", "lambda_upper", "lambda_upper_err",
         "statistical"),
        ("l_nu_vs_tan_theta", "tan_theta", "l_nu", "l_nu_err", "statistical"),
    ]  # fmt: skip
    # A pile too shallow for its creep zone (the creep still fast at the bed) has no
    # lambda of its own: its l_nu counts, its lambda does not.
    deep_enough = ~flowing["creep_reaches_bed"].fillna(False).astype(bool)
    groups = list(flowing.groupby(["mu_g", "mu_w", "reading"]))
    # Every wall friction together (reading "all mu_w", mu_w NaN): does one line hold
    # whatever mu_w, against h or against h_v?
    ladders = flowing[flowing["reading"] == "default"]
    groups += [((mu_g, math.nan, "all mu_w"), part)
               for mu_g, part in ladders.groupby("mu_g") if part["mu_w"].nunique() > 1]  # fmt: skip
    for (mu_g, mu_w, read), part in groups:
        if len(part) < 2:  # a single test of a reading: no line (its row is in points)
            continue
        for name, x, y, err, weights in fits_to_make:
            good = part[np.isfinite(part[x]) & np.isfinite(part[y]) & (part[err] > 0)]
            if y != "l_nu":
                good = good[deep_enough.loc[good.index]]
            fit = fits.fit_line(good[x], good[y], good[err])
            row = {"relation": name, "mu_g": mu_g, "mu_w": mu_w, "reading": read,
                   "weights": weights, "gap": float(part["gap"].iloc[0]),
                   "n_points": len(good)}  # fmt: skip
            if fit.ok:
                chi2 = fit.chi2_reduced
                birge = math.sqrt(max(1.0, chi2)) if np.isfinite(chi2) else 1.0
                row.update(slope=fit["slope"].value, slope_err=fit["slope"].stderr * birge,
                           intercept=fit["intercept"].value,
                           intercept_err=fit["intercept"].stderr * birge,
                           chi2_reduced=chi2, error_scale=birge,
                           x_min=float(good[x].min()), x_max=float(good[x].max()))  # fmt: skip
            else:
                row["reason"] = fit.reason
            rows.append(row)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ figures
def _figure(ncols: int = 1, size=(5.5, 4.5)):
    fig = Figure(figsize=(size[0] * ncols, size[1]), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]


def _save(fig: Figure, out: Path, name: str) -> None:
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for ext in ("png", "pdf"):
        fig.savefig(out / "figures" / f"{name}.{ext}", dpi=130)


def _series(table: pd.DataFrame, stores: dict[str, Path]) -> list[plots.ProfileSeries]:
    out = []
    for _, row in table.iterrows():
        path = stores[row["store"]] / "points" / row["hash"]
        if not (path / "profiles.csv").exists() or not (path / "analysis.json").exists():
            continue
        out.append(plots.ProfileSeries(
            label=rf"$\theta = {row['theta']:g}^\circ$", name=f"{row['theta']:g} deg",
            theta=float(row["theta"]), profiles=pd.read_csv(path / "profiles.csv"),
            analysis=_json(path / "analysis.json"),
        ))  # fmt: skip
    return out


def _pair(mu_g: float, mu_w: float) -> str:
    return f"mu_g{mu_g:g}_mu_w{mu_w:g}"


def _paper_profiles(series, part: pd.DataFrame, rel: pd.DataFrame, mu_g, mu_w, out: Path):
    """The paper's Fig. 2 (phi against depth below the free surface, y - y0, with l_nu vs
    tan(theta) and its line in an inset) and Fig. 3 (V_x semi-log against y - y0, linear
    in an inset) for one friction pair."""
    colors = plots._colors(len(series))
    fig, (ax,) = _figure(size=(5.5, 5.0))
    inset = ax.inset_axes((0.58, 0.1, 0.38, 0.32))
    for s, color in zip(series, colors, strict=True):
        t, y0 = s.profiles, s.value("y0")
        ax.plot(t[s.phi_column], t["y"] - y0, "-", lw=1.0, color=color, label=s.label)
    ax.set(xlabel=r"$\phi$", ylabel=r"$(y - y_0)/d$", ylim=(-40, 15), xlim=(0, 1.0))
    ax.legend(loc="upper left", fontsize="x-small", frameon=False)
    tan = np.tan(np.radians(part["theta"]))
    inset.errorbar(tan, part["l_nu"], yerr=part["l_nu_err"], fmt="o", ms=3, color="k")
    r = rel[(rel["relation"] == "l_nu_vs_tan_theta") & np.isclose(rel["mu_g"], mu_g)
            & np.isclose(rel["mu_w"], mu_w) & (rel["reading"] == "default")]  # fmt: skip
    if len(r) and np.isfinite(r.iloc[0].get("slope", math.nan)):
        r = r.iloc[0]
        xs = np.linspace(r["x_min"], r["x_max"], 20)
        inset.plot(xs, r["slope"] * xs + r["intercept"], "-", lw=0.8, color="k")
        inset.set_title(rf"$l_\nu = {r['slope']:.2f}\,\tan\theta {r['intercept']:+.2f}$",
                        fontsize="x-small")  # fmt: skip
    inset.set_xlabel(r"$\tan\theta$", fontsize="x-small")
    inset.set_ylabel(r"$l_\nu/d$", fontsize="x-small")
    inset.tick_params(labelsize="x-small")
    fig.suptitle(rf"Fig. 2: $\mu_g = {mu_g:g}$, $\mu_w = {mu_w:g}$")
    _save(fig, out, f"fig2_solid_fraction_{_pair(mu_g, mu_w)}")
    fig, (ax, inset) = _figure(2, size=(4.5, 5.0))
    for s, color in zip(series, colors, strict=True):
        t, y0 = s.profiles, s.value("y0")
        ok = t["vx"] > 0
        ax.plot(t["vx"][ok], (t["y"] - y0)[ok], "-", lw=1.0, color=color, label=s.label)
        inset.plot(t["vx"], t["y"] - y0, "-", lw=0.8, color=color)
    ax.set(xscale="log", xlabel=r"$V_x/\sqrt{gd}$", ylabel=r"$(y - y_0)/d$", xlim=(1e-6, 20),
           ylim=(-100, 15))  # fmt: skip
    ax.legend(loc="upper left", fontsize="x-small", frameon=False)
    inset.set(ylim=(-40, 15), xlabel=r"$V_x/\sqrt{gd}$", ylabel=r"$(y - y_0)/d$")
    fig.suptitle(rf"Fig. 3: $\mu_g = {mu_g:g}$, $\mu_w = {mu_w:g}$")
    _save(fig, out, f"fig3_velocity_{_pair(mu_g, mu_w)}")


def figures(table: pd.DataFrame, rel: pd.DataFrame, stores: dict[str, Path], out: Path):
    notes: list[str] = []
    base = table[(table["status"].isin(FLOWING)) & (table["reading"] == "default")]
    for (mu_g, mu_w), part in base.groupby(["mu_g", "mu_w"]):
        series = _series(part, stores)
        if not series:
            continue
        fig, (a, b, c) = _figure(3)
        plots.plot_solid_fraction(series, ax=a, notes=notes)
        plots.plot_velocity(series, ax=b, notes=notes)
        for s, color in zip(series, plots._colors(len(series)), strict=True):
            t = s.profiles
            if "decay_length" in t:
                # only where the local slope is measured (relative error below a half)
                ok = (np.isfinite(t["decay_length"]) & (t["decay_length"] < 50)
                      & (t["decay_length_err"] < 0.5 * t["decay_length"].abs()))  # fmt: skip
                c.errorbar(t["decay_length"][ok], t["y"][ok], xerr=t["decay_length_err"][ok],
                           fmt=".-", ms=3, lw=0.8, elinewidth=0.5, color=color,
                           label=s.label)  # fmt: skip
        c.set(xlabel=r"local decay length $1/(d \ln V_x/dy)$ / d", ylabel="y/d", xlim=(0, 20))
        c.legend(fontsize="x-small", frameon=False)
        fig.suptitle(rf"$\mu_g = {mu_g:g}$, $\mu_w = {mu_w:g}$")
        _save(fig, out, f"profiles_{_pair(mu_g, mu_w)}")
        fig, (ax,) = _figure()
        plots.plot_mu_of_i(series, ax=ax, notes=notes)
        ax.set_title(rf"$\mu_g = {mu_g:g}$, $\mu_w = {mu_w:g}$")
        ax.legend(fontsize="small", frameon=False)
        from matplotlib.ticker import NullFormatter

        ax.xaxis.set_minor_formatter(NullFormatter())
        _save(fig, out, f"mu_of_i_{_pair(mu_g, mu_w)}")
        _paper_profiles(series, part, rel, mu_g, mu_w, out)
    # Fig. 4 (a) mu_g = 0.3, series in mu_w; (b) mu_w = 1, series in mu_g. Columns: lambda
    # against both thicknesses; rows: both readings of the creep window (the tool's
    # longest run, with its window systematic in the error bars; the top two decades).
    # Open symbols: points whose creep reaches the bed (not in the lines).
    panels = (("fig4a", "mu_g", 0.3, "mu_w"), ("fig4b", "mu_w", 1.0, "mu_g"))
    readings = (("lambda", "longest run (tool's rule)"), ("lambda_upper", "top two decades"))
    for tag, fixed, value, other in panels:
        part = base[np.isclose(base[fixed], value)]
        fig = Figure(figsize=(11, 9), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(2, 2)
        groups = part.groupby(other)
        for (key, sub), color in zip(groups, plots._colors(groups.ngroups), strict=False):
            bed = sub["creep_reaches_bed"].fillna(False).astype(bool)
            for (lam, _), axes in zip(readings, grid, strict=True):
                for ax, x in zip(axes, ("h", "h_velocity"), strict=True):
                    err = (np.hypot(sub["lambda_err"], sub["lambda_sys"].fillna(0))
                           if lam == "lambda" else sub["lambda_upper_err"])  # fmt: skip
                    for mask, face in ((~bed, color), (bed, "none")):
                        ax.errorbar(sub[x][mask], sub[lam][mask], yerr=err[mask],
                                    xerr=sub[f"{x}_err"][mask].fillna(0), fmt="o", ms=4,
                                    capsize=2, color=color, mfc=face,
                                    label=rf"$\mu_{other[-1]} = {key:g}$" if face is color
                                    else None)  # fmt: skip
                    r = rel[(rel["relation"] == f"{lam}_vs_{x}") & np.isclose(rel[fixed], value)
                            & np.isclose(rel[other], key) & (rel["reading"] == "default")
                            & (rel["weights"] == "statistical")]  # fmt: skip
                    if len(r) and np.isfinite(r.iloc[0].get("slope", math.nan)):
                        r = r.iloc[0]
                        xs = np.linspace(r["x_min"], r["x_max"], 20)
                        ax.plot(xs, r["slope"] * xs + r["intercept"], "-", lw=1, color=color)
        xlabels = ("h = 2 l_nu (tanh of phi) / d", "h_v (from V_x) / d")
        for (_, name), axes in zip(readings, grid, strict=True):
            for ax, xl in zip(axes, xlabels, strict=True):
                ax.set(xlabel=xl, ylabel=r"$\lambda$ / d",
                       title=rf"$\mu_{fixed[-1]} = {value:g}$; creep window: {name}")  # fmt: skip
                if ax.get_legend_handles_labels()[0]:
                    ax.legend(fontsize="small", frameon=False)
        _save(fig, out, f"{tag}_lambda_vs_h")
    fig, axes = _figure(2)
    pairs = base.groupby(["mu_g", "mu_w"])
    for ((mu_g, mu_w), sub), color in zip(pairs, plots._colors(pairs.ngroups), strict=False):
        pair = rf"$\mu_g = {mu_g:g}, \mu_w = {mu_w:g}$"
        axes[0].errorbar(sub["theta"], sub["h"], yerr=sub["h_err"], fmt="o-", color=color,
                         label=f"h (tanh), {pair}")  # fmt: skip
        axes[0].plot(sub["theta"], sub["h_velocity"], "s--", color=color,
                     label=f"h_v (velocity), {pair}")  # fmt: skip
        axes[1].errorbar(sub["theta"], sub["lambda"], yerr=np.hypot(sub["lambda_err"],
                         sub["lambda_sys"].fillna(0)), fmt="o-", color=color,
                         label=pair)  # fmt: skip
    axes[0].set(xlabel=r"$\theta$ (degrees)", ylabel="thickness / d")
    axes[1].set(xlabel=r"$\theta$ (degrees)", ylabel=r"$\lambda$ / d")
    for ax in axes:
        ax.legend(fontsize="x-small", frameon=False)
    _save(fig, out, "thickness_vs_theta")
    return notes


def _fmt(value: float, err: float | None = None, digits: int = 3) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    if err is None or not np.isfinite(err):
        return f"{value:.{digits}g}"
    return f"{value:.{digits}g} +- {err:.2g}"


def markdown_tables(table: pd.DataFrame, rel: pd.DataFrame) -> str:
    """The points and relations as Markdown tables (for validation/REPORT.md)."""
    lines = ["| store | reading | theta | mu_g | mu_w | gap | grains | status | phi0 | h (tanh) | "
             "h_v | "
             "lambda (vx) +- stat (window) | lambda (displacements) | flow rate | T surface | "
             "lambda drift (3 parts) | core-h |",
             "|" + " --- |" * 17]  # fmt: skip
    for _, r in table.iterrows():
        lam = _fmt(r["lambda"], r["lambda_err"])
        if np.isfinite(r["lambda_sys"]):
            lam += f" ({r['lambda_sys']:.2g})"
        lines.append(
            f"| {r['store']} | {r['reading']} | {r['theta']:g} | {r['mu_g']:g} | {r['mu_w']:g} | "
            f"{r['gap']:.3g} | "
            f"{r['count']} | {r['status']} | {_fmt(r['phi0'], r['phi0_err'])} | "
            f"{_fmt(r['h'], r['h_err'])} | {_fmt(r['h_velocity'])} | {lam} | "
            f"{_fmt(r['lambda_displacement'], r['lambda_displacement_err'])} | "
            f"{_fmt(r['flow_rate'], r['flow_rate_err'])} | {_fmt(r['surface_temperature'])} | "
            f"{r['lambda_drift'] or '-'} | {_fmt(r['core_h'], digits=2)} |"
        )
    lines += ["", "| relation | mu_g | mu_w | reading | weights | points | slope | intercept | "
              "chi2/dof | x range |", "|" + " --- |" * 10]  # fmt: skip
    for _, r in rel.iterrows():
        if np.isfinite(r.get("slope", np.nan)):
            lines.append(
                f"| {r['relation']} | {r['mu_g']:g} | {r['mu_w']:g} | {r['reading']} | "
                f"{r['weights']} | "
                f"{r['n_points']} | {_fmt(r['slope'], r['slope_err'])} | "
                f"{_fmt(r['intercept'], r['intercept_err'])} | {_fmt(r['chi2_reduced'])} | "
                f"{r['x_min']:.3g}-{r['x_max']:.3g} |"
            )
        else:
            lines.append(
                f"| {r['relation']} | {r['mu_g']:g} | {r['mu_w']:g} | {r['reading']} | "
                f"{r['weights']} | "
                f"{r['n_points']} | - | - | - | {r.get('reason', '')} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stores", nargs="*", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "study")
    args = parser.parse_args(argv)
    stores = args.stores or sorted(p.parent for p in (HERE / "store").glob("*/index.json"))
    if not stores:
        print("no sweep stores found", file=sys.stderr)
        return 2
    table = collect(stores)
    rel = relations(table)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "points.csv", index=False, float_format="%.6g")
    rel.to_csv(args.out / "relations.csv", index=False, float_format="%.6g")
    notes = figures(table, rel, {s.name: s for s in stores}, args.out)
    (args.out / "points.md").write_text(markdown_tables(table, rel))
    (args.out / "figures" / "notes.txt").write_text("\n".join(notes) + "\n")
    cols = ["store", "theta", "mu_g", "mu_w", "gap", "count", "status", "phi0", "h", "h_err",
            "h_velocity", "lambda", "lambda_err", "lambda_sys", "lambda_displacement",
            "lambda_displacement_err", "dilation_width", "flow_rate", "surface_temperature",
            "core_h"]  # fmt: skip
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(table[[c for c in cols if c in table]].to_string(index=False, float_format="%.3g"))
        print(rel.to_string(index=False, float_format="%.3g"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
