"""h, lambda_below_h and lambda_top over the first part of each replica's averaging window.

    python validation/short_windows.py [validation/store/replicas]

For every finished point of the store with raw data (raw/*.xz or LAMMPS's own files), the
fits (the tanh fit on the projected disc sum, as the study) over the first 5e5 and 1e6
steps of its averaging window and over the whole: what a target-precision stop at the
shortest window would have given (validation/REPORT.md, "Time to result").
"""

from __future__ import annotations

import sys
from pathlib import Path

from lammps_heap import rundir
from lammps_heap.analysis import measure
from lammps_heap.analysis.profiles import build_profiles
from lammps_heap.config import load_config
from lammps_heap.outputs import read_ave_chunk, read_snapshots
from lammps_heap.rundir import raw

LENGTHS = (500_000, 1_000_000)


def fits_over(point: Path, length: int | None) -> dict[str, tuple[float, float]]:
    config = load_config(point / rundir.CONFIG)
    w0, w1 = rundir.read_json(point / rundir.SUMMARY)["steps"]["averaging_window"]
    end = w1 if length is None else w0 + length
    with raw.raw_files(point) as files:
        chunks = read_ave_chunk(files[raw.PROFILES])
        snapshots = read_snapshots(files[raw.SNAPSHOTS], w0, end)
    profiles = build_profiles(chunks, measure.cell_of(config), (w0, end), snapshots)
    found = measure.table_fits(profiles.table, "phi_projected")
    picks = {"h": ("solid_fraction", "h"), "lambda_below_h": ("creep_below_h", "lambda"),
             "lambda_top": ("creep_top", "lambda")}  # fmt: skip
    return {q: (found[f][p].value, found[f][p].stderr) for q, (f, p) in picks.items()}


def main(argv: list[str]) -> int:
    store = Path(argv[0]) if argv else Path(__file__).parent / "store" / "replicas"
    print("point,mu_g,mu_w,seed,window_steps,quantity,value,stderr")
    for point in sorted((store / "points").glob("*")):
        summary = rundir.read_json(point / rundir.SUMMARY) or {}
        if summary.get("status") != "done" or not raw.has_profiles(point):
            continue
        config = load_config(point / rundir.CONFIG)
        w0, w1 = summary["steps"]["averaging_window"]
        for length in (*LENGTHS, None):
            head = (f"{point.name},{config.material.mu_g:g},{config.material.mu_w:g},"
                    f"{config.protocol.seed},{length or w1 - w0}")  # fmt: skip
            for q, (value, err) in fits_over(point, length).items():
                print(f"{head},{q},{value:.4f},{err:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
