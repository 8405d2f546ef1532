"""Run (or re-analyse) the reference point and record its results in validation/results.

    python validation/reference_point.py [--run-dir DIR] [--skip-run] [--out RESULTS]

Runs validation/reference-34deg.toml into DIR through the Python API (unless --skip-run),
analyses it, packs its raw data (every profile block and the window's snapshots, xz:
lammps_heap.rundir.raw), copies the small outputs (summary, analysis, steady-state
verdict, profiles, monitored series, run log) and raw/ into
validation/results/reference-34deg/, so that `lammps-heap analyze` of that folder
recomputes its analysis.json from a fresh clone, and draws profiles.png there with the
package's own drawings: phi (the mid-plane section fitted, and the projected discs
counted at their centres), V_x (semi-log) with the three lambda readings, mu against I,
and the local decay length against (y0 - y)/h and (y0 - y)/h_v.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import lammps_heap as lh
from lammps_heap.rundir import raw

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "reference-34deg.toml"
RESULTS = HERE / "results" / "reference-34deg"
KEEP = ("summary.json", "analysis.json", "steady.json", "profiles.csv", "monitor.csv",
        "run.log", "config.toml")  # fmt: skip


def figure(analysis: lh.Analysis, out: Path) -> None:
    """phi(y), V_x(y) and mu(I) with their fits (lammps_heap.plots), and phi counted at
    the discs' centres beside the exact disc areas."""
    axes = lh.plot_run_profiles(analysis, label=r"$\theta = 34^\circ$")
    t = analysis.profiles
    axes[0].plot(t["phi_disc_centre"], t["y"], "-", lw=0.6, alpha=0.6, color="grey",
                 label="discs at centres")  # fmt: skip
    axes[0].legend(fontsize=8, frameon=False)
    axes[0].figure.savefig(out, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run-dir", default=str(HERE.parent / "runs" / "reference-34deg"))
    parser.add_argument("--skip-run", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS,
                        help="where to record it (default: results/reference-34deg)")  # fmt: skip
    args = parser.parse_args()
    run_dir, results = Path(args.run_dir), args.out
    if not args.skip_run:
        try:
            summary = lh.run_point(lh.load_config(CONFIG), run_dir)
            print(f"{summary.status}: {summary.message}")
        except lh.LammpsHeapError as exc:  # e.g. DIR holds a run: analyse what is there
            print(f"not run: {exc}", file=sys.stderr)
    analysis = lh.analyze(run_dir)  # writes analysis.json and profiles.csv
    results.mkdir(parents=True, exist_ok=True)
    summary = lh.RunSummary.load(run_dir)
    window = summary.steps.averaging_window if summary.steps is not None else None
    if (run_dir / raw.PROFILES).exists() and window is not None:
        raw.pack(run_dir, window)
        shutil.rmtree(results / raw.RAW_DIR, ignore_errors=True)
        shutil.copytree(run_dir / raw.RAW_DIR, results / raw.RAW_DIR)
    for name in KEEP:
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, results / name)
    figure(analysis, results / "profiles.png")
    print(f"recorded in {results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
