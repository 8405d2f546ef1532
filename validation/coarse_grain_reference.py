"""Coarse graining on the 34-degree reference point (issue 12): binned against kernel
coarse-grained profiles, the momentum balance depth by depth, mu(I), and the w-plateau.

    python validation/coarse_grain_reference.py --run-dir DIR [--widths 0.1,0.2,...]

DIR is a run of validation/reference-34deg.toml made with per-contact output:

    lammps-heap run validation/reference-34deg.toml --set output.contacts=true \\
        --set output.dump_every=10000 --out DIR

Writes into validation/results/coarse-grain/: analysis.json (binned and coarse-grained
fits side by side, w = 0.5 d), profiles.csv and profiles_cg.csv, plateau.csv (fits and
residuals against w), and the figures momentum_balance.png, plateau.png, mu_of_i.png.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import lammps_heap as lh
from lammps_heap.analysis import measure
from lammps_heap.analysis.fits import mu_of_i
from lammps_heap.analysis.profiles import build_profiles
from lammps_heap.config import load_config
from lammps_heap.outputs import read_ave_chunk, read_snapshots
from lammps_heap.plots.common import new_figure

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "coarse-grain"
WIDTHS = (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5)
PLATEAU_QUANTITIES = ("phi0", "y0", "h", "lambda", "mu_s", "I0")
PROFILE_WIDTHS = (0.1, 0.3, 0.5, 1.0)


def plateau(run_dir: Path, analysis: lh.Analysis, widths: tuple[float, ...]):
    """The coarse-grained fits and balance residuals for each kernel width, and the
    profiles at PROFILE_WIDTHS."""
    config = load_config(run_dir / "config.toml")
    window = analysis.window
    assert window is not None
    snapshots = read_snapshots(run_dir / "grains.dump", *window)
    contacts = measure.read_contact_window(run_dir, window, snapshots)
    chunks = read_ave_chunk(run_dir / "profiles.dat")
    binned = build_profiles(chunks, measure.cell_of(config), window, snapshots)
    y0 = analysis.value("y0")
    rows, tables = [], {}
    for w in widths:
        t0 = time.perf_counter()
        cg = measure.coarse_analysis(
            snapshots, contacts, config, binned, lh.Kernel("gaussian", w), y0
        )
        row: dict[str, float] = {"width": w, "seconds": time.perf_counter() - t0}
        for q in PLATEAU_QUANTITIES:
            e = cg.estimate(q)
            row[q] = e.value if e else np.nan
            row[f"{q}_err"] = e.stderr if e else np.nan
        for name in ("balance", "balance_per_bin"):
            b = getattr(cg, name)
            row[f"{name}_residual_xy"] = b.residual_xy
            row[f"{name}_residual_yy"] = b.residual_yy
        rows.append(row)
        if any(abs(w - p) < 1e-9 for p in PROFILE_WIDTHS):
            tables[w] = cg.profiles
        print(f"w = {w:g}: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items() if k != "width"))
    return pd.DataFrame(rows), tables


def figure_balance(analysis: lh.Analysis, out: Path) -> None:
    """sigma_xy and sigma_yy measured against predicted, binned and coarse-grained, and
    the depth-by-depth residual."""
    coarse = analysis.coarse
    assert coarse is not None and analysis.balance is not None and coarse.balance is not None
    fig = new_figure((11, 4.8))
    axes = fig.subplots(1, 3)
    binned, cg = analysis.balance.table, coarse.balance.table
    y0 = analysis.value("y0")
    for ax, comp, sign in ((axes[0], "sigma_xy", 1.0), (axes[1], "sigma_yy", -1.0)):
        ax.plot(sign * binned[comp], binned["y"], ".", ms=4, color="grey", label="binned")
        ax.plot(sign * cg[comp], cg["y"], "-", color="C0", label="coarse-grained")
        ax.plot(sign * cg[f"{comp}_predicted"], cg["y"], "--", color="k",
                label="weight - walls (CG density)")  # fmt: skip
        ax.plot(sign * binned[f"{comp}_predicted"], binned["y"], ":", color="C3",
                label="weight - walls (binned)")  # fmt: skip
        ax.set_xlabel(r"$\sigma_{xy}$" if comp == "sigma_xy" else r"$-\sigma_{yy}$")
        ax.set_ylabel("y / d")
        ax.set_ylim(0, y0 + 3)
        ax.axhline(y0, color="k", lw=0.5)
    axes[0].legend(fontsize=7, frameon=False)
    scale = np.abs(cg["sigma_xy_predicted"][(cg["y"] >= 1.5) & (cg["y"] <= y0)]).max()
    for table, label, style in ((binned, "binned", ".-"), (cg, "coarse-grained", "-")):
        inside = (table["y"] >= 1.5) & (table["y"] <= y0)
        res = (table["sigma_xy"] - table["sigma_xy_predicted"]) / scale
        axes[2].plot(res[inside], table["y"][inside], style, label=label, ms=3)
    axes[2].axvline(0, color="k", lw=0.5)
    axes[2].set_xlabel(r"($\sigma_{xy}$ - predicted) / max |predicted|")
    axes[2].set_ylabel("y / d")
    b, c = coarse.binned_balance_per_bin, coarse.balance_per_bin
    assert b is not None and c is not None
    axes[2].set_title(
        f"depth by depth: binned {b.residual_xy:.3f}, CG {c.residual_xy:.3f}", fontsize=9
    )
    axes[2].legend(fontsize=7, frameon=False)
    fig.suptitle(
        rf"Momentum balance, $\theta = 34^\circ$, Gaussian kernel w = {coarse.kernel.width:g} d"
    )
    fig.savefig(out, dpi=120)


def figure_plateau(table: pd.DataFrame, profiles: dict[float, pd.DataFrame], y0: float, out: Path):
    fig = new_figure((12, 4.8))
    axes = fig.subplots(1, 4)
    for w, t in profiles.items():
        axes[0].plot(t["phi_projected"], t["y"], "-", lw=1, label=f"w = {w:g} d")
        axes[1].plot(t["sigma_xy"], t["y"], "-", lw=1, label=f"w = {w:g} d")
        axes[2].semilogx(np.clip(t["vx"], 1e-7, None), t["y"], "-", lw=1, label=f"w = {w:g} d")
    axes[0].set_xlabel(r"$\phi_{disc}$")
    axes[1].set_xlabel(r"$\sigma_{xy}$")
    axes[2].set_xlabel(r"$V_x$ / $\sqrt{gd}$")
    for ax in axes[:3]:
        ax.set_ylabel("y / d")
        ax.set_ylim(0, y0 + 3)
    axes[0].legend(fontsize=7, frameon=False)
    ax = axes[3]
    for q in ("h", "lambda", "mu_s", "phi0"):
        ref = table.loc[(table["width"] - 0.5).abs().idxmin(), q]
        ax.errorbar(table["width"], table[q] / ref, yerr=table[f"{q}_err"] / abs(ref), marker="o",
                    ms=3, capsize=2, label=f"{q} / {q}(0.5 d)")  # fmt: skip
    ax.plot(table["width"], table["balance_per_bin_residual_xy"], "k^-", ms=3,
            label=r"balance residual $\sigma_{xy}$ (per depth)")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("kernel width w / d")
    ax.axhline(1, color="k", lw=0.5)
    ax.legend(fontsize=6, frameon=False)
    ax.set_title("fits against w", fontsize=9)
    fig.suptitle(r"w-plateau of the coarse-grained fields, $\theta = 34^\circ$")
    fig.savefig(out, dpi=120)


def figure_mu(analysis: lh.Analysis, out: Path) -> None:
    coarse = analysis.coarse
    assert coarse is not None
    fig = new_figure((6, 4.5))
    ax = fig.subplots()
    for side, table, label, color in (
        (analysis, analysis.profiles, "binned", "grey"),
        (coarse, coarse.profiles, f"coarse-grained (w = {coarse.kernel.width:g} d)", "C0"),
    ):
        fit = side.mu_of_i
        if fit.window is None:
            continue
        lo, hi = fit.window
        sel = (table["inertial_number"] >= lo) & (table["inertial_number"] <= hi)
        sel &= table["y"] > (side.creep.window[1] if side.creep.ok and side.creep.window else 0)
        ax.errorbar(table["inertial_number"][sel], table["mu"][sel], yerr=table["mu_err"][sel],
                    fmt="o", ms=3, color=color, label=label, capsize=2)  # fmt: skip
        if fit.ok:
            i = np.geomspace(lo, hi, 100)
            ms, m2, i0 = fit["mu_s"].value, fit["mu_2"].value, fit["I0"].value
            ax.plot(i, mu_of_i(i, ms, m2, i0), "-", color=color,
                    label=f"I0 = {i0:.3g} +- {fit['I0'].stderr:.2g}")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("I")
    ax.set_ylabel(r"$\mu = \tau / P$")
    ax.legend(fontsize=7, frameon=False)
    ax.set_title(r"$\mu(I)$, dense flow above the creep zone, $\theta = 34^\circ$", fontsize=9)
    fig.savefig(out, dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run-dir", required=True)
    parser.add_argument("--widths", default=",".join(f"{w:g}" for w in WIDTHS))
    parser.add_argument("--width", type=float, default=0.5, help="the headline kernel width")
    args = parser.parse_args()
    run_dir = Path(args.run_dir)
    widths = tuple(float(w) for w in args.widths.split(","))
    analysis = lh.analyze(run_dir, coarse_grain=lh.Kernel("gaussian", args.width))
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in ("analysis.json", "profiles.csv", "profiles_cg.csv", "summary.json", "config.toml"):
        shutil.copy2(run_dir / name, RESULTS / name)
    print(lh.analysis.format_report(analysis))
    figure_balance(analysis, RESULTS / "momentum_balance.png")
    figure_mu(analysis, RESULTS / "mu_of_i.png")
    table, profiles = plateau(run_dir, analysis, widths)
    table.to_csv(RESULTS / "plateau.csv", index=False, float_format="%.6g")
    figure_plateau(table, profiles, analysis.value("y0"), RESULTS / "plateau.png")
    print(f"recorded in {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
