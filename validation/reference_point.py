"""Run (or re-analyse) the reference point and record its results in validation/results.

    python validation/reference_point.py [--run-dir DIR] [--skip-run]

Runs validation/reference-34deg.toml into DIR through the Python API (unless --skip-run),
analyses it, copies the small outputs (summary, analysis, steady-state verdict, profiles,
monitored series, run log) into validation/results/reference-34deg/ and draws
profiles.png there with the package's own drawings: phi (exact disc areas, and discs
counted at their centres) and V_x (semi-log) against y with their fits, and mu against I.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import lammps_heap as lh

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
    axes[0].figure.savefig(out, dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run-dir", default=str(HERE.parent / "runs" / "reference-34deg"))
    parser.add_argument("--skip-run", action="store_true")
    args = parser.parse_args()
    run_dir = Path(args.run_dir)
    if not args.skip_run:
        try:
            summary = lh.run_point(lh.load_config(CONFIG), run_dir)
            print(f"{summary.status}: {summary.message}")
        except lh.LammpsHeapError as exc:  # e.g. DIR holds a run: analyse what is there
            print(f"not run: {exc}", file=sys.stderr)
    analysis = lh.analyze(run_dir)  # writes analysis.json and profiles.csv
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in KEEP:
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, RESULTS / name)
    figure(analysis, RESULTS / "profiles.png")
    print(f"recorded in {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
