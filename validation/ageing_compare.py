"""The creep's ageing on independent trajectories of one point (issue 20, item 3).

    python validation/ageing_compare.py [RESULTS_DIR ...] [--out validation/results/ageing-compare]

Each RESULTS_DIR holds a trajectory's ageing.csv (validation/ageing.py: every window of 5e5
steps from the tilt analysed as an averaging window; default: results/ageing, seed 20260,
and results/ageing-seed2, seed 20261). One trajectory cannot tell a systematic ageing from
a slow fluctuation; independent seeds can. For each trajectory and each epoch of time since
the tilt (EPOCHS, in sqrt(d/g)): the windows' mean of lambda_below_h and h, the SD between
windows, their mean stated error, and the drift from the early to the late epoch with its
error (SD / sqrt(windows) of each epoch, combined). Then the same over the trajectories
together, and that drift again once lambda's dependence on the flow's own window-to-window
fluctuations (flow rate, h_v) is fitted out. Writes ageing_compare.csv and
ageing_compare.png/.pdf (each trajectory's lambda_below_h and h against time, and their
window-by-window mean); where the trajectories have their windows of several widths
(validation/ageing.py --scatter), ageing_compare_scatter.csv: the SD between windows of
each width, pooled, against their stated errors.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lammps_heap.plots.common import save

HERE = Path(__file__).resolve().parent
DEFAULT = (HERE / "results" / "ageing", HERE / "results" / "ageing-seed2")
# Epochs of time since the tilt, sqrt(d/g) (a window of 5e5 steps is 35): the first window,
# the committed protocol's span (0.5e6-5e6 steps), and the late half (5e6-1e7 steps).
EPOCHS = {"first": (0.0, 35.0), "early": (35.0, 350.0), "late": (350.0, 700.0)}
QUANTITIES = ("lambda_below_h", "h")
SCATTER = "ageing_scatter_windows.csv"  # validation/ageing.py --scatter


def trajectory_label(results_dir: Path) -> str:
    """The seed of a results directory's trajectory, from its name (ageing: 20260)."""
    return {"ageing": "seed 20260", "ageing-seed2": "seed 20261"}.get(
        results_dir.name, results_dir.name)  # fmt: skip


def epoch_rows(table: pd.DataFrame, label: str) -> list[dict]:
    """One row per (quantity, epoch): the windows whose middle lies in the epoch, their
    mean with its error SD / sqrt(n), SD between windows, mean stated error and count;
    then the drift late - early with error sqrt(SD_e^2/n_e + SD_l^2/n_l): an epoch's
    windows taken as independent samples (where successive windows are correlated, this
    understates the error; the trajectories' spread is the check)."""
    rows = []
    for q in QUANTITIES:
        stats = {}
        for name, (lo, hi) in EPOCHS.items():
            got = table[(table["t"] > lo) & (table["t"] <= hi) & np.isfinite(table[q])]
            n = len(got)
            sd = float(got[q].std(ddof=1)) if n > 1 else math.nan
            stats[name] = (float(got[q].mean()) if n else math.nan, sd, n)
            rows.append({"trajectory": label, "quantity": q, "epoch": name,
                         "t_from": lo, "t_to": hi, "n_windows": n, "mean": stats[name][0],
                         "error": sd / math.sqrt(n) if n > 1 else math.nan,
                         "sd_between_windows": sd,
                         "mean_stated_error": float(got[f"{q}_err"].mean()) if n else math.nan,
                         })  # fmt: skip
        (m_e, s_e, n_e), (m_l, s_l, n_l) = stats["early"], stats["late"]
        err = math.sqrt(s_e**2 / n_e + s_l**2 / n_l) if n_e > 1 and n_l > 1 else math.nan
        rows.append({"trajectory": label, "quantity": q, "epoch": "drift late - early",
                     "mean": m_l - m_e, "error": err, "n_windows": n_e + n_l})  # fmt: skip
    return rows


def pooled_rows(rows: list[dict]) -> list[dict]:
    """Each quantity's drift over the trajectories: their mean, with the error of that mean
    from each trajectory's own error (sqrt(sum e_i^2) / n), and the SD between the
    trajectories' drifts (NaN for one), to set beside it."""
    out = []
    table = pd.DataFrame(rows)
    for q in QUANTITIES:
        drift = table[(table["quantity"] == q) & (table["epoch"] == "drift late - early")]
        values = drift["mean"].to_numpy()
        n = len(values)
        err = float(np.sqrt((drift["error"].to_numpy() ** 2).sum()) / n)
        out.append({"trajectory": f"all {n}", "quantity": q, "epoch": "drift late - early",
                    "mean": float(values.mean()), "error": err,
                    "sd_between_trajectories": float(values.std(ddof=1)) if n > 1 else math.nan,
                    "n_windows": int(drift["n_windows"].sum())})  # fmt: skip
    return out


def flow_corrected_rows(tables: dict[str, pd.DataFrame], covariate: str) -> list[dict]:
    """Is the late - early drift of lambda_below_h more than the flow's own? Over the
    windows after the first (lambda's own transient), pooled over the trajectories, the
    least-squares fit lambda = a_k + b (X - mean X) + c [late], a_k one offset per
    trajectory, X the window's ``covariate`` (flow_rate or h_velocity): b, how much
    lambda follows the flow's fluctuations, and c, the drift left once it has; their
    standard errors from the residuals (windows taken as independent)."""
    parts = []
    for k, table in enumerate(tables.values()):
        got = table[(table["t"] > EPOCHS["first"][1]) & np.isfinite(table["lambda_below_h"])
                    & np.isfinite(table[covariate])]  # fmt: skip
        parts.append(got.assign(k=k))
    data = pd.concat(parts, ignore_index=True)
    n_traj = len(tables)
    x = data[covariate].to_numpy() - data[covariate].mean()
    late = (data["t"] > EPOCHS["late"][0]).to_numpy(float)
    offsets = [(data["k"] == k).to_numpy(float) for k in range(n_traj)]
    design = np.column_stack([*offsets, x, late])
    y = data["lambda_below_h"].to_numpy()
    dof = len(y) - design.shape[1]
    if dof <= 0:
        return []
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ coef
    cov = float(resid @ resid / dof) * np.linalg.inv(design.T @ design)
    names = (f"slope on {covariate}", f"drift late - early, {covariate} fitted out")
    return [{"trajectory": f"all {n_traj}", "quantity": "lambda_below_h", "epoch": name,
             "mean": float(coef[j]), "error": float(np.sqrt(cov[j, j])), "n_windows": len(y)}
            for name, j in zip(names, (n_traj, n_traj + 1), strict=True)]  # fmt: skip


def scatter_rows(windows: dict[str, pd.DataFrame]) -> list[dict]:
    """The honest error of a window of each width, pooled over the trajectories (each
    one's ageing_scatter_windows.csv, validation/ageing.py --scatter): the SD of the
    windows about their own trajectory's mean, pooled with n - k degrees of freedom, the
    mean stated error, their ratio, and the SD over all windows about the common mean
    (which adds the difference between the trajectories)."""
    rows = []
    joined = pd.concat([w.assign(trajectory=label) for label, w in windows.items()])
    for (width, q), group in joined.groupby(["width", "quantity"]):
        group = group[np.isfinite(group["value"])]
        dev = group["value"] - group.groupby("trajectory")["value"].transform("mean")
        dof = len(group) - group["trajectory"].nunique()
        pooled = float(np.sqrt((dev**2).sum() / dof)) if dof > 0 else math.nan
        stated = float(group["stated"].mean())
        rows.append({"width": width, "quantity": q, "n_windows": len(group),
                     "n_trajectories": group["trajectory"].nunique(), "mean": group["value"].mean(),
                     "sd_within_pooled": pooled, "sd_all": float(group["value"].std(ddof=1)),
                     "mean_stated_error": stated,
                     "ratio_within": pooled / stated if stated > 0 else math.nan})  # fmt: skip
    return rows


def long_windows(table: pd.DataFrame) -> pd.DataFrame:
    """ageing_scatter_windows.csv as (width, quantity, value, stated) rows."""
    rows = [{"width": row["width"], "quantity": q, "value": row[q], "stated": row[f"{q}_err"]}
            for _, row in table.iterrows() for q in QUANTITIES]  # fmt: skip
    return pd.DataFrame(rows)


def figure(tables: dict[str, pd.DataFrame], out: Path) -> None:
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, q, word in zip(axes, QUANTITIES, (r"$\lambda$ below h / d", "h (tanh) / d"),
                           strict=True):  # fmt: skip
        for label, table in tables.items():
            ax.errorbar(table["t"], table[q], yerr=table[f"{q}_err"], fmt="o-", ms=3,
                        capsize=2, alpha=0.7, label=label)  # fmt: skip
        if len(tables) > 1:
            joined = pd.concat([t[["t", q]] for t in tables.values()])
            mean = joined.groupby("t")[q].mean()
            ax.plot(mean.index, mean.to_numpy(), "k-", lw=2, label="mean")
        for lo, _hi in EPOCHS.values():
            if lo > 0:
                ax.axvline(lo, color="0.7", lw=0.8, ls=":")
        ax.set(xscale="log", xlabel=r"time since the tilt / $\sqrt{d/g}$", ylabel=word)
        ax.legend(fontsize="small", frameon=False)
    save(fig, out, "ageing_compare", dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_dirs", nargs="*", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "ageing-compare")
    args = parser.parse_args(argv)
    dirs = args.results_dirs or [d for d in DEFAULT if (d / "ageing.csv").exists()]
    if not dirs:
        print("no ageing.csv found: run validation/ageing.py first", file=sys.stderr)
        return 2
    tables = {trajectory_label(d): pd.read_csv(d / "ageing.csv") for d in dirs}
    rows = [row for label, table in tables.items() for row in epoch_rows(table, label)]
    rows += pooled_rows(rows)
    for covariate in ("flow_rate", "h_velocity"):
        rows += flow_corrected_rows(tables, covariate)
    result = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    result.to_csv(args.out / "ageing_compare.csv", index=False, float_format="%.5g")
    scattered = {trajectory_label(d): long_windows(pd.read_csv(d / SCATTER))
                 for d in dirs if (d / SCATTER).exists()}  # fmt: skip
    if scattered:
        spread = pd.DataFrame(scatter_rows(scattered))
        spread.to_csv(args.out / "ageing_compare_scatter.csv", index=False,
                      float_format="%.5g")  # fmt: skip
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(spread.to_string(index=False))
    figure(tables, args.out)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(result.to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
