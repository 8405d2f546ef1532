"""How the creep ages (issue 19, item 3): a point's measurements over successive windows
from the tilt on.

    python validation/ageing.py [RUN_DIR] [--window 500000] [--out validation/results/ageing]
                                [--protocols] [--scatter] [--only-extras]

RUN_DIR: a run directory with its profile blocks and snapshots, live or archived in raw/
(default: the point of validation/store/ageing). Every window of --window steps from the
tilt on is analysed as the package analyses an averaging window (the same profiles, fits,
error rule and time-block jackknife; the tanh fit on the projected disc sum, as the
validation study): h, h_v, the flow rate (monitor.csv) and lambda in every reading, with
their errors. Writes ageing.csv (one row per window) and ageing.png/.pdf (each quantity
against the time since the tilt), and fits lambda(t) in each reading to a logarithm
lambda = a + b ln(t) and a power law lambda = c t^p (ageing_fits.csv, weighted, under the
package's error rule), against a constant (chi2/dof of each). --protocols: each
(transient, window) of TRANSIENTS x WIDTHS measured on the same trajectory, its steps
against the committed protocol's and its distance from the late value
(ageing_protocols.csv): what a shorter protocol would have reported. --scatter: the
trajectory after lambda's own transient cut into non-overlapping windows of 5e5 to 2.5e6
steps, the SD between the windows of each width against their stated errors
(ageing_scatter.csv; the windows of ageing.csv are not analysed again): the honest error
of a window of that length. --only-extras: only --protocols and --scatter.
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

from lammps_heap import rundir
from lammps_heap.analysis import fits
from lammps_heap.analysis.measure import (
    QUANTITIES,
    block_jackknife,
    cell_of,
    phi_column_of,
    table_fits,
)
from lammps_heap.analysis.profiles import build_profiles
from lammps_heap.analysis.results import stated_estimate
from lammps_heap.analysis.stats import mean_and_error
from lammps_heap.config import load_config
from lammps_heap.outputs import read_ave_chunk, read_snapshots
from lammps_heap.plots.common import save
from lammps_heap.rundir import raw

HERE = Path(__file__).resolve().parent
READINGS = ("lambda_below_h", "lambda_top", "lambda")
WORDS = {"lambda_below_h": "below h (the paper's)", "lambda_top": "top two decades",
         "lambda": "longest run"}  # fmt: skip
COLUMNS = ("h", "h_velocity", "phi0", *READINGS)


class Trajectory:
    """A run's profile blocks and snapshots from the tilt on, live or archived in raw/,
    any window of which is analysed as the package analyses an averaging window (use as a
    context manager: archives are decompressed for its lifetime)."""

    def __init__(self, run_dir: Path, solid_fraction: str = "projected") -> None:
        self.config = load_config(run_dir / rundir.CONFIG)
        summary = rundir.read_json(run_dir / rundir.SUMMARY) or {}
        state = rundir.read_json(run_dir / rundir.STATE) or {}  # a live run: its checkpoint's
        tilt = (summary.get("steps") or {}).get("tilt") or state.get("tilt_step")
        if tilt is None:
            raise SystemExit(f"{run_dir}: not tilted yet (no tilt step in summary.json or "
                             "state.json)")  # fmt: skip
        self.tilt, self.dt = int(tilt), self.config.protocol.timestep
        self.run_dir, self.solid_fraction = run_dir, solid_fraction
        self.monitor = pd.read_csv(run_dir / rundir.MONITOR)
        self.cell = cell_of(self.config)

    def __enter__(self) -> Trajectory:
        self._files = raw.raw_files(self.run_dir)
        files = self._files.__enter__()
        self.chunks = read_ave_chunk(files[raw.PROFILES])
        self.last = int(self.chunks["step"].max())
        self.dump = files[raw.SNAPSHOTS]
        return self

    def __exit__(self, *exc: object) -> None:
        self._files.__exit__(*exc)

    def measure(self, lo: int, hi: int) -> dict:
        """Every quantity over the window (lo, hi] of steps, with its error (max of the
        fit's under the error rule and the time-block jackknife's), and the flow rate."""
        window = (lo, hi)
        snaps = read_snapshots(self.dump, *window) if self.dump is not None else []
        profiles = build_profiles(self.chunks, self.cell, window, snaps or None)
        column = phi_column_of(profiles.table, self.solid_fraction)
        found = table_fits(profiles.table, column)
        jack = block_jackknife(self.chunks, self.cell, window, snaps, profiles.table, column)
        row = {"first_step": lo, "last_step": hi, "t": ((lo + hi) / 2 - self.tilt) * self.dt,
               "n_blocks": profiles.n_blocks, "n_snapshots": profiles.n_snapshots}  # fmt: skip
        for q in COLUMNS:
            fit_name, param = QUANTITIES[q]
            est = stated_estimate(found[fit_name], param, jack.get(q, math.nan))
            row[q], row[f"{q}_err"] = (est.value, est.stderr) if est else (math.nan, math.nan)
            if q in READINGS:
                row[f"{q}_lo"], row[f"{q}_hi"] = found[fit_name].window or (math.nan, math.nan)
        monitor = self.monitor
        inside = (monitor["step"] > lo) & (monitor["step"] <= hi)
        mean, err = mean_and_error(monitor["flow_rate"][inside].to_numpy()[:, None])
        row["flow_rate"], row["flow_rate_err"] = float(mean[0]), float(err[0])
        print(f"  window ({lo}, {hi}]: h {row['h']:.3g}, lambda_below_h "
              f"{row['lambda_below_h']:.3g}, lambda_top {row['lambda_top']:.3g}",
              file=sys.stderr)  # fmt: skip
        return row


def windows(run_dir: Path, width: int, solid_fraction: str = "projected") -> pd.DataFrame:
    """One row per window of ``width`` steps from the tilt: its steps, its time since the
    tilt (sqrt(d/g), at the window's middle) and every quantity with its error."""
    with Trajectory(run_dir, solid_fraction) as run:
        return pd.DataFrame([run.measure(lo, lo + width)
                             for lo in range(run.tilt, run.last - width + 1, width)])  # fmt: skip


# The protocols compared: the committed one (a transient of 1.5e6 steps, the detector's
# minimum, then 1.5e6 averaged) and shorter ones, each a window of the same trajectory.
TRANSIENTS = (500_000, 1_000_000, 1_500_000, 2_000_000, 3_000_000)
WIDTHS = (500_000, 1_000_000, 1_500_000)
COMMITTED = (1_500_000, 1_500_000)


def protocols(run_dir: Path, late_from: int = 5_000_000) -> pd.DataFrame:
    """Each (transient T, window W): the window (tilt + T, tilt + T + W] analysed as an
    averaging window, its steps in all (settle + T + W, as a point's LAMMPS cost), and each
    quantity's difference from the late value (the window from tilt + ``late_from`` to the
    end) in units of the two errors combined."""
    with Trajectory(run_dir) as run:
        late = run.measure(run.tilt + late_from, run.last)
        settle = run.config.protocol.settle_steps
        rows = []
        for transient in TRANSIENTS:
            for width in WIDTHS:
                lo = run.tilt + transient
                if lo + width > run.tilt + late_from:
                    continue
                row = {"transient": transient, "width": width,
                       "steps": settle + transient + width,
                       **run.measure(lo, lo + width)}  # fmt: skip
                for q in ("h", *READINGS):
                    err = math.hypot(row[f"{q}_err"], late[f"{q}_err"])
                    row[f"{q}_late"] = late[q]
                    row[f"{q}_late_err"] = late[f"{q}_err"]
                    row[f"{q}_off_sigma"] = (row[q] - late[q]) / err if err > 0 else math.nan
                rows.append(row)
    table = pd.DataFrame(rows)
    base = table[(table["transient"] == COMMITTED[0]) & (table["width"] == COMMITTED[1])]
    if len(base):
        table["cost_vs_committed"] = table["steps"] / float(base["steps"].iloc[0])
    return table


# Windows for the scatter between windows: from the end of lambda's own transient (the
# first 5e5 steps read 8.1 d against about 6 after) to the end of the run.
SCATTER_WIDTHS = (500_000, 1_000_000, 1_500_000, 2_500_000)
SCATTER_FROM = 500_000


def scatter(run_dir: Path, widths: tuple[int, ...] = SCATTER_WIDTHS,
            start: int = SCATTER_FROM, known: pd.DataFrame | None = None,
            ) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """The honest error of a window of each width: the trajectory from tilt + ``start`` cut
    into non-overlapping windows of that width, each analysed as an averaging window (or
    taken from ``known``, rows of windows already measured: ageing.csv, to its 6 digits).
    Per width and quantity: how many windows, their mean, the SD between them and their
    mean stated error, and the ratio of the two (1 where the stated errors are honest;
    above 1 where something slower than the windows, a fluctuation or a drift, moves
    them). Returns (the summary, every window's row)."""
    done = {} if known is None else {(int(r["first_step"]), int(r["last_step"])): r.to_dict()
                                     for _, r in known.iterrows()}  # fmt: skip
    rows, summary = [], []
    with Trajectory(run_dir) as run:
        for width in widths:
            got = pd.DataFrame([{"width": width, **(done.get((lo, lo + width))
                                                    or run.measure(lo, lo + width))}
                                for lo in range(run.tilt + start, run.last - width + 1,
                                                width)])  # fmt: skip
            rows.append(got)
            for q in COLUMNS:
                good = got[np.isfinite(got[q])]
                sd = float(good[q].std(ddof=1)) if len(good) > 1 else math.nan
                stated = float(good[f"{q}_err"].mean()) if len(good) else math.nan
                summary.append({"width": width, "quantity": q, "n_windows": len(good),
                                "mean": float(good[q].mean()), "sd_between_windows": sd,
                                "mean_stated_error": stated,
                                "ratio": sd / stated if stated > 0 else math.nan})  # fmt: skip
    return pd.DataFrame(summary), pd.concat(rows, ignore_index=True)


def time_fits(table: pd.DataFrame) -> pd.DataFrame:
    """lambda(t) of each reading against a constant, a logarithm a + b ln t and a power
    law c t^p (a line in ln lambda against ln t), weighted by the windows' errors under
    the package's error rule."""
    rows = []
    for q in (*READINGS, "h"):
        good = table[np.isfinite(table[q]) & (table[f"{q}_err"] > 0)]
        if len(good) < 3:
            continue
        t, y, e = good["t"].to_numpy(), good[q].to_numpy(), good[f"{q}_err"].to_numpy()
        w = 1 / e**2
        mean = float((w * y).sum() / w.sum())
        chi2_const = float((w * (y - mean) ** 2).sum() / (len(y) - 1))
        log = fits.fit_line(np.log(t), y, e)
        power = fits.fit_line(np.log(t), np.log(y), e / y)
        rows.append({
            "quantity": q, "n_windows": len(good), "mean": mean, "chi2_constant": chi2_const,
            "log_a": log["intercept"].value, "log_b": log["slope"].value,
            "log_b_err": log["slope"].stderr, "chi2_log": log.chi2_reduced,
            "power_c": math.exp(power["intercept"].value), "power_p": power["slope"].value,
            "power_p_err": power["slope"].stderr, "chi2_power": power.chi2_reduced,
        })  # fmt: skip
    return pd.DataFrame(rows)


def figure(table: pd.DataFrame, out: Path) -> None:
    fig = Figure(figsize=(11, 8), layout="constrained")
    FigureCanvasAgg(fig)
    (a, b), (c, d) = fig.subplots(2, 2)
    for q, color in zip(READINGS, ("tab:red", "tab:green", "tab:purple"), strict=True):
        a.errorbar(table["t"], table[q], yerr=table[f"{q}_err"], fmt="o-", ms=3, capsize=2,
                   color=color, label=f"$\\lambda$ {WORDS[q]}")  # fmt: skip
    a.set(xscale="log", xlabel=r"time since the tilt / $\sqrt{d/g}$", ylabel=r"$\lambda$ / d")
    a.legend(fontsize="small", frameon=False)
    b.errorbar(table["t"], table["h"], yerr=table["h_err"], fmt="o-", ms=3, label="h (tanh)")
    b.plot(table["t"], table["h_velocity"], "s--", ms=3, label="h_v (velocity)")
    b.set(xscale="log", xlabel=r"time since the tilt / $\sqrt{d/g}$", ylabel="thickness / d")
    b.legend(fontsize="small", frameon=False)
    c.errorbar(table["t"], table["flow_rate"], yerr=table["flow_rate_err"], fmt="o-", ms=3)
    c.set(xscale="log", xlabel=r"time since the tilt / $\sqrt{d/g}$",
          ylabel=r"flow rate $\sum m v_x / L$ / $m\sqrt{g/d}$")  # fmt: skip
    for q, color in zip(READINGS, ("tab:red", "tab:green", "tab:purple"), strict=True):
        d.plot(table["t"], table[f"{q}_lo"], "v-", ms=3, color=color, label=f"{WORDS[q]}: bottom")
        d.plot(table["t"], table[f"{q}_hi"], "^--", ms=3, color=color, label="top")
    d.set(xscale="log", xlabel=r"time since the tilt / $\sqrt{d/g}$",
          ylabel="the readings' windows: y / d")  # fmt: skip
    d.legend(fontsize="x-small", frameon=False, ncol=2)
    save(fig, out, "ageing", dpi=110)


def ageing_point() -> Path | None:
    """The ageing run's point directory in validation/store/ageing, if it is there."""
    found = sorted((HERE / "store" / "ageing" / "points").glob("*"))
    return found[0] if found else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", type=Path)
    parser.add_argument("--window", type=int, default=500_000)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "ageing")
    parser.add_argument("--protocols", action="store_true",
                        help="also compare shorter protocols with the committed one: "
                        "ageing_protocols.csv")  # fmt: skip
    parser.add_argument("--scatter", action="store_true",
                        help="also the scatter between non-overlapping windows of each "
                        "width against their stated errors: ageing_scatter.csv")  # fmt: skip
    parser.add_argument(
        "--only-extras",
        action="store_true",
        help="skip the windows of --window (ageing.csv kept as it is)",
    )
    args = parser.parse_args(argv)
    run_dir = args.run_dir or ageing_point()
    if run_dir is None:
        print("no ageing point in validation/store/ageing: run its sweep", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.only_extras:
        table = windows(run_dir, args.window)
        table.to_csv(args.out / "ageing.csv", index=False, float_format="%.6g")
        forms = time_fits(table)
        forms.to_csv(args.out / "ageing_fits.csv", index=False, float_format="%.5g")
        figure(table, args.out)
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(table[["t", "h", "h_velocity", "flow_rate", *READINGS]].to_string(index=False))
            print(forms.to_string(index=False))
    if args.scatter:
        known = table if not args.only_extras else None
        if known is None and (args.out / "ageing.csv").exists():
            known = pd.read_csv(args.out / "ageing.csv")
        summary, every = scatter(run_dir, known=known)
        summary.to_csv(args.out / "ageing_scatter.csv", index=False, float_format="%.5g")
        every.to_csv(args.out / "ageing_scatter_windows.csv", index=False, float_format="%.6g")
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(summary.to_string(index=False))
    if args.protocols:
        table = protocols(run_dir)
        table.to_csv(args.out / "ageing_protocols.csv", index=False, float_format="%.6g")
        shown = ["transient", "width", "cost_vs_committed", "h", "h_err", "h_off_sigma",
                 "lambda_below_h", "lambda_below_h_err", "lambda_below_h_off_sigma"]  # fmt: skip
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(table[[c for c in shown if c in table]].to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
