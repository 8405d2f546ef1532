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

import lammps_heap as lh
from lammps_heap import plots
from lammps_heap.analysis import fits
from lammps_heap.analysis.stats import combine_replicas
from lammps_heap.plots.common import save

HERE = Path(__file__).resolve().parent
FLOWING = ("done",)


# The headline quantities read from each point's analysis.json, and the lambda readings
# with the analysis.json key of their window.
QUANTITIES = (
    "phi0", "phi0_midplane", "phi0_projected", "phi0_covered", "y0", "l_nu", "h",
    "h_velocity", "lambda_below_h", "lambda_top", "lambda", "lambda_displacement", "mu_s",
    "mu_2", "I0",
)  # fmt: skip
READINGS = (
    ("lambda_below_h", "creep_below_h_window"), ("lambda_top", "creep_top_window"),
    ("lambda", "creep_window"), ("lambda_displacement", "creep_displacement_window"),
)  # fmt: skip
READING_WORDS = {
    "lambda_below_h": "below h (the paper's reading)",
    "lambda_top": "top two decades of creep",
    "lambda": "longest creep run",
    "lambda_displacement": "longest run, displacements",
}
# A configuration: what makes two points replicas of each other (all but the seed).
CONFIG_KEY = ("mu_g", "mu_w", "gap", "d_max", "count", "mass_model", "theta", "reading")


def _float(x) -> float:
    return math.nan if x is None else float(x)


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
    for key in QUANTITIES:
        row[key], row[f"{key}_err"] = _value(doc, key)
        entry = doc.get(key) or {}
        row[f"{key}_err_fit"] = _float(entry.get("stderr_fit"))
        row[f"{key}_err_jackknife"] = _float(entry.get("stderr_jackknife"))
    analysis = lh.Analysis.load(path) if (path / "profiles.csv").exists() else None
    for name, window_key in READINGS:
        row[f"{name}_sys"] = _float(doc.get(f"{name}_systematic"))
        row[f"{name}_lo"], row[f"{name}_hi"] = doc.get(window_key) or [math.nan, math.nan]
        row[f"{name}_bed_clearance"] = (
            analysis.bed_clearance(name) if analysis is not None else math.nan
        )
        row[f"{name}_bed_limited"] = bool(analysis is not None and analysis.bed_limited(name))
    # h by the tanh fit of each 2D solid fraction (the study fits the projected sum)
    for definition in ("midplane", "covered"):
        fit = (doc.get("fits") or {}).get(f"solid_fraction_{definition}") or {}
        row[f"h_{definition}"] = _float((fit.get("h") or {}).get("value"))
    row["raw_data"] = (path / "raw").is_dir()
    row["schema"] = doc.get("schema", 1)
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


# What a ladder varies: a point whose sweep also varies anything else is a test of a
# reading of the paper (readings-68.toml), not a ladder point. A seed replica
# (replicas.toml) is a ladder point: the replicas of one configuration are combined.
LADDER_AXES = ("protocol.theta", "material.mu_g", "material.mu_w", "protocol.seed")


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


def combine(table: pd.DataFrame) -> pd.DataFrame:
    """One row per configuration (:data:`CONFIG_KEY`: all but the seed), the seed
    replicas combined by the package's one rule (lammps_heap.analysis.stats.
    combine_replicas: the mean, with the larger of the propagated error and the spread
    over sqrt(n)); a configuration of one seed keeps its row as it is. ``n_seeds`` says
    how many finished seeds entered (unfinished ones are left out until they finish); a
    reading is bed-limited when any replica's is."""
    rows = []
    for _, group in table.groupby(list(CONFIG_KEY), sort=False, dropna=False):
        finished = group[group["status"].isin(FLOWING)]
        part = finished if len(finished) else group.iloc[:1]  # unfinished seeds wait
        row = part.iloc[0].to_dict()
        row["n_seeds"] = len(part)
        row["seeds"] = ";".join(str(s) for s in part["seed"])
        if len(part) > 1:
            for key in QUANTITIES:
                mean = combine_replicas(part[key].to_numpy(), part[f"{key}_err"].to_numpy())
                row[key], row[f"{key}_err"] = mean.value, mean.stderr
                if f"{key}_err_replica" in part:
                    rep = combine_replicas(part[key].to_numpy(), part[f"{key}_err_replica"])
                    row[f"{key}_err_replica"] = rep.stderr
            for name, _ in READINGS:
                row[f"{name}_sys"] = float(part[f"{name}_sys"].mean())
                row[f"{name}_bed_limited"] = bool(part[f"{name}_bed_limited"].any())
        rows.append(row)
    return pd.DataFrame(rows).reset_index(drop=True)


REPLICA_QUANTITIES = (
    "phi0_projected", "phi0_midplane", "phi0_covered", "h", "h_velocity", "lambda_below_h",
    "lambda_top", "lambda", "lambda_displacement", "mu_s", "mu_2", "I0",
)  # fmt: skip


def replica_spread(table: pd.DataFrame) -> pd.DataFrame:
    """For every configuration run with more than one seed and every quantity: the
    replica mean, the replica standard deviation (n - 1), the mean stated error of one
    replica, their ratio (near 1 when the error bars are honest), the same ratio for the
    fit's error alone (stderr_fit) and for the jackknife's alone where it was made."""
    rows = []
    flowing = table[table["status"].isin(FLOWING)]
    for key, part in flowing.groupby(list(CONFIG_KEY), sort=False, dropna=False):
        if len(part) < 2:
            continue
        base = dict(zip(CONFIG_KEY, key, strict=True))
        for q in REPLICA_QUANTITIES:
            values = part[q].to_numpy(float)
            good = np.isfinite(values)
            if good.sum() < 2:
                continue
            sd = float(np.std(values[good], ddof=1))
            err = float(np.nanmean(part[f"{q}_err"].to_numpy(float)[good]))
            fit = float(np.nanmean(part[f"{q}_err_fit"].to_numpy(float)[good]))
            jack = part[f"{q}_err_jackknife"].to_numpy(float)[good]
            jack_mean = float(np.nanmean(jack)) if np.isfinite(jack).any() else math.nan
            rep_col = f"{q}_err_replica"
            rep = math.nan
            if rep_col in part:
                rep = float(np.nanmean(part[rep_col].to_numpy(float)[good]))
            rows.append({
                **base, "quantity": q, "n_seeds": int(good.sum()),
                "seeds": ";".join(str(s) for s in part["seed"][good]),
                "mean": float(values[good].mean()), "sd": sd, "stated_err": err,
                "sd_over_err": sd / err if err > 0 else math.nan,
                "sd_over_fit_err": sd / fit if fit > 0 else math.nan,
                "sd_over_jackknife_err": sd / jack_mean if jack_mean > 0 else math.nan,
                "sd_over_replica_err": sd / rep if rep > 0 else math.nan,
            })  # fmt: skip
    return pd.DataFrame(rows)


def sample_terms(spread: pd.DataFrame) -> pd.DataFrame:
    """Per quantity, the seed-to-seed scatter the stated errors miss, as a fraction of the
    value: s^2 = max(0, sum (n_i - 1) (SD_i^2 - err_i^2) / mean_i^2 / sum (n_i - 1)), pooled
    over the replicated configurations (SD_i the replica SD, err_i the mean stated error).
    A seed is another pile (another packing, another bumpy bed): what one run's time
    blocks cannot see. 0 where the stated errors already cover the replicas' spread."""
    rows = []
    for q, part in spread.groupby("quantity", sort=False):
        k = (part["n_seeds"] - 1).to_numpy(float)
        excess = (part["sd"] ** 2 - part["stated_err"] ** 2) / part["mean"] ** 2
        s2 = float((k * excess.to_numpy(float)).sum() / k.sum())
        rows.append({"quantity": q, "dof": int(k.sum()), "sample_rel": math.sqrt(max(s2, 0.0))})
    return pd.DataFrame(rows)


def with_replica_errors(table: pd.DataFrame, terms: pd.DataFrame) -> pd.DataFrame:
    """``{q}_err_replica`` = sqrt(err^2 + (s value)^2) for every point (s from
    :func:`sample_terms`; the stated error where no replica measured s): the error of one
    seed's value as an estimate of the configuration's, the one claims are decided with."""
    out = table.copy()
    s = dict(zip(terms["quantity"], terms["sample_rel"], strict=True)) if len(terms) else {}
    for q in QUANTITIES:
        rel = s.get(POOLED_AS.get(q, q), 0.0)
        out[f"{q}_err_replica"] = np.hypot(out[f"{q}_err"], rel * out[q].abs())
    return out


# phi0 is the projected sum's in the study (REPORT.md, "Solid fraction")
POOLED_AS = {"phi0": "phi0_projected"}


def pooled_spread(spread: pd.DataFrame) -> pd.DataFrame:
    """Per quantity, over every replicated configuration: the pooled ratio of the replica
    spread to the stated error, sqrt(sum (n_i - 1) SD_i^2 / err_i^2 / sum (n_i - 1)), with
    its degrees of freedom and the 68 % interval of a ratio estimated from that many
    (chi-square; a ratio of 1 inside it: the stated errors are not refuted)."""
    from scipy import stats as sps

    rows = []
    for q, part in spread.groupby("quantity", sort=False):
        dof = int((part["n_seeds"] - 1).sum())
        for column, name in (("sd_over_err", "stated"), ("sd_over_fit_err", "fit"),
                             ("sd_over_jackknife_err", "jackknife"),
                             ("sd_over_replica_err", "replica")):  # fmt: skip
            good = part[np.isfinite(part[column])]
            k = int((good["n_seeds"] - 1).sum())
            if not k:
                continue
            ratio = math.sqrt(float(((good["n_seeds"] - 1) * good[column] ** 2).sum()) / k)
            lo, hi = (math.sqrt(sps.chi2.ppf(p, k) / k) for p in (0.16, 0.84))
            rows.append({"quantity": q, "error": name, "dof": k, "ratio": ratio,
                         "ratio_lo": ratio / hi, "ratio_hi": ratio / lo})  # fmt: skip
        del dof
    return pd.DataFrame(rows)


def relations(combined: pd.DataFrame) -> pd.DataFrame:
    """Affine fits per friction pair and reading over the flowing configurations (seed
    replicas combined, :func:`combine`), for every lambda reading against h (tanh) and
    h_v (velocity), and l_nu against tan(theta).

    Each lambda relation is fitted three times (column ``weights``): with lambda's
    statistical error alone, with its statistical error and window systematic in
    quadrature, and with the replica-based error (:func:`with_replica_errors`).
    fits.fit_line's error rule widens every point's error by the same extra scatter when
    the points miss the line by more than their errors (``scatter``; chi2_reduced is that
    of the stated errors), so a line never claims more precision than its own scatter. A
    configuration whose reading is bed-limited stays out of that reading's lines.
    """
    rows = []
    flowing = combined[combined["status"].isin(FLOWING)]
    flowing = flowing.assign(tan_theta=np.tan(np.radians(flowing["theta"])))
    fits_to_make = [("l_nu_vs_tan_theta", "tan_theta", "l_nu", "statistical")]
    for name, _ in READINGS:
        for x in ("h", "h_velocity"):
            for weights in ("statistical", "statistical+window", "replica"):
                fits_to_make.append((f"{name}_vs_{x}", x, name, weights))
    groups = list(flowing.groupby(["mu_g", "mu_w", "reading"]))
    # Every wall friction together (reading "all mu_w", mu_w NaN): does one line hold
    # whatever mu_w, against h or against h_v?
    ladders = flowing[flowing["reading"] == "default"]
    groups += [((mu_g, math.nan, "all mu_w"), part)
               for mu_g, part in ladders.groupby("mu_g") if part["mu_w"].nunique() > 1]  # fmt: skip
    for (mu_g, mu_w, read), part in groups:
        if len(part) < 2:  # a single test of a reading: no line (its row is in points)
            continue
        for name, x, y, weights in fits_to_make:
            err = part[f"{y}_err"]
            if weights == "statistical+window":
                err = np.hypot(err, part[f"{y}_sys"].fillna(0))
            elif weights == "replica":
                err = part[f"{y}_err_replica"]
            good = np.isfinite(part[x]) & np.isfinite(part[y]) & (err > 0)
            if y != "l_nu":
                good &= ~part[f"{y}_bed_limited"].astype(bool)
            sel = part[good]
            fit = fits.fit_line(sel[x], sel[y], err[good])
            row = {"relation": name, "mu_g": mu_g, "mu_w": mu_w, "reading": read,
                   "weights": weights,
                   "gap": float(part["gap"].iloc[0]), "n_points": len(sel)}  # fmt: skip
            if fit.ok:
                row.update(slope=fit["slope"].value, slope_err=fit["slope"].stderr,
                           intercept=fit["intercept"].value,
                           intercept_err=fit["intercept"].stderr,
                           chi2_reduced=fit.chi2_reduced, scatter=fit.scatter,
                           x_min=float(sel[x].min()), x_max=float(sel[x].max()))  # fmt: skip
            else:
                row["reason"] = fit.reason
            rows.append(row)
    return pd.DataFrame(rows)


# Claims 6 and 7 decided with the replica-based errors: a configuration against another
# friction's ladder at the same h (the ladder's lambda interpolated linearly in h between
# its two configurations that bracket the h, each with its replica-based error). The
# ladder takes the 180 d pile's points too (the depth changes the flow in nothing but
# whether the creep reaches the bed: REPORT.md), not its bed-limited ones.
COMPARISONS = (
    ("claim 6: mu_w 0.6 against 1", (0.3, 0.6, 64.0), (0.3, 1.0)),
    ("claim 6: mu_w 1 against 0.6", (0.3, 1.0, 64.0), (0.3, 0.6)),
    ("claim 7: mu_g 0.5 against 0.3", (0.5, 1.0, 62.0), (0.3, 1.0)),
)
COMPARED = ("lambda_below_h", "lambda_top", "lambda")


def comparisons(combined: pd.DataFrame) -> pd.DataFrame:
    """For each of :data:`COMPARISONS` and each reading: the configuration's lambda, the
    other ladder's at the same h, their difference with its replica-based error (the
    interpolation's error from its two ends; h's own error moves the ladder's value by
    its local slope times err_h, included) and the difference in those errors."""
    ladders = combined[(combined["reading"] == "default") & (combined["gap"] == 1.32)
                       & combined["status"].isin(FLOWING)]  # fmt: skip
    rows = []
    for claim, (mu_g, mu_w, theta), (lg, lw) in COMPARISONS:
        sel = ladders[(ladders["mu_g"] == mu_g) & (ladders["mu_w"] == mu_w)
                      & (ladders["theta"] == theta) & (ladders["count"] == 2670)]  # fmt: skip
        if sel.empty:
            continue
        a = sel.iloc[0]
        for q in COMPARED:
            ladder = ladders[(ladders["mu_g"] == lg) & (ladders["mu_w"] == lw)
                             & ~ladders[f"{q}_bed_limited"].astype(bool)]  # fmt: skip
            ladder = ladder[np.isfinite(ladder[q]) & np.isfinite(ladder["h"])].sort_values("h")
            below, above = ladder[ladder["h"] <= a["h"]], ladder[ladder["h"] > a["h"]]
            if below.empty or above.empty:
                continue
            lo, hi = below.iloc[-1], above.iloc[0]
            w = (a["h"] - lo["h"]) / (hi["h"] - lo["h"])
            other = (1 - w) * lo[q] + w * hi[q]
            slope = (hi[q] - lo[q]) / (hi["h"] - lo["h"])
            other_err = math.hypot((1 - w) * lo[f"{q}_err_replica"], w * hi[f"{q}_err_replica"])
            err = math.hypot(a[f"{q}_err_replica"], other_err, slope * a["h_err_replica"])
            rows.append({
                "claim": claim, "reading": q, "theta": theta, "h": a["h"],
                "h_err_replica": a["h_err_replica"], "n_seeds": int(a["n_seeds"]),
                "lambda": a[q], "lambda_err_replica": a[f"{q}_err_replica"],
                "ladder": f"mu_g {lg:g}, mu_w {lw:g}",
                "ladder_thetas": f"{lo['theta']:g};{hi['theta']:g}", "ladder_lambda": other,
                "ladder_lambda_err": other_err, "difference": a[q] - other,
                "difference_err": err, "z": (a[q] - other) / err,
            })  # fmt: skip
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ figures
def _figure(ncols: int = 1, size=(5.5, 4.5)):
    fig = Figure(figsize=(size[0] * ncols, size[1]), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]


def _save(fig: Figure, out: Path, name: str) -> None:
    (out / "figures").mkdir(parents=True, exist_ok=True)
    save(fig, out / "figures", name, dpi=130)


def _series(table: pd.DataFrame, stores: dict[str, Path]) -> list[plots.ProfileSeries]:
    """The profiles of each row's point (for combined replicas, the first seed's)."""
    out = []
    for (_, row), label in zip(table.iterrows(), _labels(table), strict=True):
        path = stores[row["store"]] / "points" / row["hash"]
        if not (path / "profiles.csv").exists() or not (path / "analysis.json").exists():
            continue
        out.append(plots.ProfileSeries(
            label=label, name=f"{row['theta']:g} deg, {row['count']} grains",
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
    # the inset sits below the free surface at small phi, where no profile runs (the bulk
    # is at phi ~ 0.87), the legend above the surface at large phi
    inset = ax.inset_axes((0.1, 0.08, 0.4, 0.36))
    for s, color in zip(series, colors, strict=True):
        t, y0 = s.profiles, s.value("y0")
        ax.errorbar(t[s.phi_column], t["y"] - y0, xerr=t.get(f"{s.phi_column}_err"), fmt="-",
                    lw=1.0, elinewidth=0.5, color=color, label=s.label)  # fmt: skip
    ax.set(xlabel=r"$\phi$ (projected disc sum)", ylabel=r"$(y - y_0)/d$", ylim=(-40, 15),
           xlim=(0, 1.0))  # fmt: skip
    ax.legend(loc="upper right", fontsize="x-small", frameon=False)
    tan = np.tan(np.radians(part["theta"]))
    inset.errorbar(tan, part["l_nu"], yerr=part["l_nu_err"], fmt="o", ms=3, capsize=2,
                   color="k")  # fmt: skip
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


def _labels(part: pd.DataFrame) -> list[str]:
    """theta = X deg for each row, with the pile's depth where two rows share an angle."""
    shared = part["theta"].duplicated(keep=False)
    return [rf"$\theta = {t:g}^\circ$" + (f", {c} grains" if dup else "")
            for t, c, dup in zip(part["theta"], part["count"], shared, strict=True)]  # fmt: skip


def figures(combined: pd.DataFrame, rel: pd.DataFrame, stores: dict[str, Path], out: Path):
    notes: list[str] = []
    base = combined[(combined["status"].isin(FLOWING)) & (combined["reading"] == "default")]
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
        c.set(xlabel=r"local decay length $1/(d \ln V_x/dy)$ / d", ylabel="y/d", xlim=(0, 25))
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
    # against both thicknesses; rows: the three readings of the creep zone, the paper's
    # first. Open symbols: configurations whose window the bed bends in that reading
    # (not in its lines), in every panel and in the legend.
    panels = (("fig4a", "mu_g", 0.3, "mu_w"), ("fig4b", "mu_w", 1.0, "mu_g"))
    readings = [name for name, _ in READINGS if name != "lambda_displacement"]
    for tag, fixed, value, other in panels:
        part = base[np.isclose(base[fixed], value)]
        fig = Figure(figsize=(11, 13), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(len(readings), 2)
        groups = part.groupby(other)
        for (key, sub), color in zip(groups, plots._colors(groups.ngroups), strict=False):
            for lam, axes in zip(readings, grid, strict=True):
                bed = sub[f"{lam}_bed_limited"].astype(bool)
                err = sub[f"{lam}_err"]
                for ax, x in zip(axes, ("h", "h_velocity"), strict=True):
                    for mask, face, suffix in ((~bed, color, ""), (bed, "none", ", bed-limited")):
                        if not mask.any():
                            continue
                        ax.errorbar(sub[x][mask], sub[lam][mask], yerr=err[mask],
                                    xerr=sub[f"{x}_err"][mask].fillna(0), fmt="o", ms=4,
                                    capsize=2, color=color, mfc=face,
                                    label=rf"$\mu_{other[-1]} = {key:g}${suffix}")  # fmt: skip
                    r = rel[(rel["relation"] == f"{lam}_vs_{x}") & np.isclose(rel[fixed], value)
                            & np.isclose(rel[other], key) & (rel["reading"] == "default")
                            & (rel["weights"] == "statistical")]  # fmt: skip
                    if len(r) and np.isfinite(r.iloc[0].get("slope", math.nan)):
                        r = r.iloc[0]
                        xs = np.linspace(r["x_min"], r["x_max"], 20)
                        ax.plot(xs, r["slope"] * xs + r["intercept"], "-", lw=1, color=color)
        xlabels = ("h = 2 l_nu (tanh of phi) / d", "h_v (from V_x) / d")
        for lam, axes in zip(readings, grid, strict=True):
            for ax, xl in zip(axes, xlabels, strict=True):
                title = rf"$\mu_{fixed[-1]} = {value:g}$; $\lambda$ {READING_WORDS[lam]}"
                ax.set(xlabel=xl, ylabel=r"$\lambda$ / d", title=title)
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
        axes[1].errorbar(sub["theta"], sub["lambda_below_h"], yerr=sub["lambda_below_h_err"],
                         fmt="o-", color=color, label=pair)  # fmt: skip
    axes[0].set(xlabel=r"$\theta$ (degrees)", ylabel="thickness / d")
    axes[1].set(xlabel=r"$\theta$ (degrees)", ylabel=r"$\lambda$ below h (the paper's) / d")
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


def _reading_cell(r, name: str) -> str:
    cell = _fmt(r[name], r[f"{name}_err"])
    if np.isfinite(r[f"{name}_sys"]):
        cell += f" ({r[f'{name}_sys']:.2g})"
    return cell + (" bed" if r[f"{name}_bed_limited"] else "")


def markdown_tables(
    table: pd.DataFrame, rel: pd.DataFrame, spread: pd.DataFrame | None = None
) -> str:
    """The points, the relations and the replica spreads as Markdown tables (for
    validation/REPORT.md). lambda: value +- stated error (window systematic); "bed": the
    bed bends that reading's window."""
    lines = ["| store | reading | theta | mu_g | mu_w | gap | grains | seed | status | phi0 "
             "(projected) | h (tanh) | h_v | lambda below h | lambda top two decades | "
             "lambda longest run | lambda (displacements) | flow rate | lambda drift (3 parts) "
             "| core-h |",
             "|" + " --- |" * 19]  # fmt: skip
    for _, r in table.iterrows():
        lines.append(
            f"| {r['store']} | {r['reading']} | {r['theta']:g} | {r['mu_g']:g} | {r['mu_w']:g} | "
            f"{r['gap']:.3g} | {r['count']} | {r['seed']} | {r['status']} | "
            f"{_fmt(r['phi0'], r['phi0_err'])} | {_fmt(r['h'], r['h_err'])} | "
            f"{_fmt(r['h_velocity'])} | {_reading_cell(r, 'lambda_below_h')} | "
            f"{_reading_cell(r, 'lambda_top')} | {_reading_cell(r, 'lambda')} | "
            f"{_fmt(r['lambda_displacement'], r['lambda_displacement_err'])} | "
            f"{_fmt(r['flow_rate'], r['flow_rate_err'])} | "
            f"{r['lambda_drift'] or '-'} | {_fmt(r['core_h'], digits=2)} |"
        )
    lines += ["", "| relation | mu_g | mu_w | reading | weights | points | slope | intercept | "
              "chi2/dof (stated) | scatter | x range |", "|" + " --- |" * 11]  # fmt: skip
    for _, r in rel.iterrows():
        if np.isfinite(r.get("slope", np.nan)):
            lines.append(
                f"| {r['relation']} | {r['mu_g']:g} | {r['mu_w']:g} | {r['reading']} | "
                f"{r['weights']} | "
                f"{r['n_points']} | {_fmt(r['slope'], r['slope_err'])} | "
                f"{_fmt(r['intercept'], r['intercept_err'])} | {_fmt(r['chi2_reduced'])} | "
                f"{_fmt(r['scatter'])} | {r['x_min']:.3g}-{r['x_max']:.3g} |"
            )
        else:
            lines.append(
                f"| {r['relation']} | {r['mu_g']:g} | {r['mu_w']:g} | {r['reading']} | "
                f"{r['weights']} | "
                f"{r['n_points']} | - | - | - | - | {r.get('reason', '')} |"
            )
    if spread is not None and len(spread):
        lines += ["", "| mu_g | mu_w | theta | quantity | seeds | replica mean | replica SD | "
                  "mean stated error | SD / stated | SD / fit error | SD / jackknife error | "
                  "SD / replica-based error |", "|" + " --- |" * 12]  # fmt: skip
        for _, r in spread.iterrows():
            lines.append(
                f"| {r['mu_g']:g} | {r['mu_w']:g} | {r['theta']:g} | {r['quantity']} | "
                f"{r['n_seeds']} | {_fmt(r['mean'], digits=4)} | {_fmt(r['sd'])} | "
                f"{_fmt(r['stated_err'])} | {_fmt(r['sd_over_err'])} | "
                f"{_fmt(r['sd_over_fit_err'])} | {_fmt(r['sd_over_jackknife_err'])} | "
                f"{_fmt(r['sd_over_replica_err'])} |"
            )
    return "\n".join(lines) + "\n"


def replica_tables(
    spread: pd.DataFrame, pooled: pd.DataFrame, terms: pd.DataFrame, compared: pd.DataFrame
) -> str:
    """The replicas' Markdown (results/study/replicas.md, quoted in REPORT.md "Replicas"):
    the pooled ratios by error, the seed-to-seed terms and the claim comparisons."""
    lines = ["# Seed replicas (written by validation/study.py)", "",
             "Pooled replica SD over each error (replicas_pooled.csv), its 68 % interval:", "",
             "| quantity | dof | stated | fit alone | jackknife alone | replica-based |",
             "|" + " --- |" * 6]  # fmt: skip
    for q, part in pooled.groupby("quantity", sort=False):
        cells = {r["error"]: f"{r['ratio']:.2g} ({r['ratio_lo']:.2g}-{r['ratio_hi']:.2g})"
                 for _, r in part.iterrows()}  # fmt: skip
        lines.append(
            f"| {q} | {int(part['dof'].max())} | "
            + " | ".join(cells.get(k, "-") for k in ("stated", "fit", "jackknife", "replica"))
            + " |"
        )
    lines += [
        "",
        "Seed-to-seed term beyond the stated errors, a fraction of the value (replica_terms.csv):",
        "",
        "| quantity | dof | s |",
        "| --- | --- | --- |",
    ]
    lines += [f"| {r['quantity']} | {r['dof']} | {r['sample_rel']:.3g} |"
              for _, r in terms.iterrows()]  # fmt: skip
    lines += ["", "Claims 6 and 7 with the replica-based errors (comparisons.csv): the "
              "configuration against the other ladder interpolated to its h:", "",
              "| claim | reading | theta | h | seeds | lambda | other ladder at that h "
              "(its angles) | difference | z |", "|" + " --- |" * 9]  # fmt: skip
    for _, r in compared.iterrows():
        lines.append(
            f"| {r['claim']} | {r['reading']} | {r['theta']:g} | "
            f"{_fmt(r['h'], r['h_err_replica'])} | {r['n_seeds']} | "
            f"{_fmt(r['lambda'], r['lambda_err_replica'])} | "
            f"{_fmt(r['ladder_lambda'], r['ladder_lambda_err'])} ({r['ladder_thetas']}) | "
            f"{_fmt(r['difference'], r['difference_err'])} | {r['z']:.2g} |"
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
    # the replica-based errors: the stated errors, then the seed-to-seed term they miss
    stated = replica_spread(table.assign(**{f"{q}_err_replica": np.nan for q in QUANTITIES}))
    terms = sample_terms(stated) if len(stated) else pd.DataFrame()
    table = with_replica_errors(table, terms)
    combined = combine(table)
    rel = relations(combined)
    spread = replica_spread(table)
    compared = comparisons(combined)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "points.csv", index=False, float_format="%.6g")
    combined.to_csv(args.out / "configurations.csv", index=False, float_format="%.6g")
    rel.to_csv(args.out / "relations.csv", index=False, float_format="%.6g")
    spread.to_csv(args.out / "replicas.csv", index=False, float_format="%.6g")
    pooled = pooled_spread(spread) if len(spread) else pd.DataFrame()
    pooled.to_csv(args.out / "replicas_pooled.csv", index=False, float_format="%.4g")
    terms.to_csv(args.out / "replica_terms.csv", index=False, float_format="%.4g")
    compared.to_csv(args.out / "comparisons.csv", index=False, float_format="%.4g")
    if len(pooled):
        (args.out / "replicas.md").write_text(replica_tables(spread, pooled, terms, compared))
    notes = figures(combined, rel, {s.name: s for s in stores}, args.out)
    (args.out / "points.md").write_text(markdown_tables(table, rel, spread))
    (args.out / "figures" / "notes.txt").write_text("\n".join(notes) + "\n")
    cols = ["store", "theta", "mu_g", "mu_w", "gap", "count", "seed", "status", "phi0", "h",
            "h_err", "h_velocity", "lambda_below_h", "lambda_below_h_err", "lambda_top",
            "lambda_top_err", "lambda", "lambda_err", "core_h"]  # fmt: skip
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table[[c for c in cols if c in table]].to_string(index=False, float_format="%.3g"))
        print(rel[rel["weights"] == "statistical"].to_string(index=False, float_format="%.3g"))
        if len(spread):
            print(spread.to_string(index=False, float_format="%.3g"))
            print(terms.to_string(index=False, float_format="%.3g"))
            print(compared.to_string(index=False, float_format="%.3g"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
