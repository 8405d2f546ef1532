"""Run (or re-analyse) the reference point and record its results in validation/results.

    python validation/reference_point.py [--run-dir DIR] [--skip-run]

Runs ``lammps-heap run validation/reference-34deg.toml --out DIR`` (unless --skip-run),
analyses it, copies the small outputs (summary, analysis, steady-state verdict, profiles,
monitored series, run log) into validation/results/reference-34deg/ and draws
profiles.png there: phi (exact disc areas) and V_x (semi-log) against y, and mu against I.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "reference-34deg.toml"
RESULTS = HERE / "results" / "reference-34deg"
KEEP = ("summary.json", "analysis.json", "steady.json", "profiles.csv", "monitor.csv",
        "run.log", "config.toml")


def figure(run_dir: Path, out: Path) -> None:
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    t = pd.read_csv(run_dir / "profiles.csv")
    a = json.loads((run_dir / "analysis.json").read_text())
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.5))
    ax = axes[0]
    ax.errorbar(t["phi_disc"], t["y"], xerr=t["phi_disc_err"], fmt=".", label="disc areas")
    ax.plot(t["phi_disc_centre"], t["y"], "-", lw=0.6, alpha=0.6, label="discs at centres")
    ax.set(xlabel=r"$\phi$", ylabel="y/d", title=f"l_nu = {a['l_nu']['value']:.2f} d")
    ax.legend(fontsize=8)
    ax = axes[1]
    good = t["vx"] > 0
    ax.errorbar(t["vx"][good], t["y"][good], xerr=t["vx_err"][good], fmt=".")
    ax.set_xscale("log")
    if a["creep_window"]:
        for y in a["creep_window"]:
            ax.axhline(y, color="grey", lw=0.5)
    lam = a["lambda"]["value"]
    ax.set(xlabel=r"$V_x/\sqrt{gd}$", ylabel="y/d",
           title="lambda = " + (f"{lam:.2f} d" if lam is not None else "n/a"))
    ax = axes[2]
    dense = (t["inertial_number"] > 0) & (t["phi_disc"] > 0.5)
    ax.errorbar(t["inertial_number"][dense], t["mu"][dense], yerr=t["mu_err"][dense], fmt=".")
    ax.set_xscale("log")
    ax.set(xlabel="I", ylabel=r"$\mu = \tau/P$", title="mu(I)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run-dir", default=str(HERE.parent / "runs" / "reference-34deg"))
    parser.add_argument("--skip-run", action="store_true")
    args = parser.parse_args()
    run_dir = Path(args.run_dir)
    lh = [sys.executable, "-m", "lammps_heap"]
    if not args.skip_run:
        subprocess.run([*lh, "run", str(CONFIG), "--out", str(run_dir)], check=False)
    subprocess.run([*lh, "analyze", str(run_dir)], check=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in KEEP:
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, RESULTS / name)
    figure(run_dir, RESULTS / "profiles.png")
    print(f"recorded in {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
