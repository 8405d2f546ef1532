"""The creep watch (steady.creep_watch_steps, issue 20 item 3) replayed on the ageing run.

    python validation/creep_watch.py [RUN_DIR] [--out validation/results/ageing]

The ageing run (validation/store/ageing: 64 degrees, mu_w 1, 1e7 steps past the tilt at a
fixed protocol) is replayed as the engine's detector would have seen it with the creep
watched: its monitored series are steady from the detector's minimum transient (1.5e6
steps after the tilt; they settle within 5e5 here, REPORT.md "Time to result"), then the
lambda_below_h of the two latest whole windows of W steps after the tilt is compared at
every window's end (lammps_heap.engine.steady.creep_settled), and the averaging window
starts at the first end where |z| <= max_z. For each (W, max_z): where that is, and what
the averaging windows of 5e5 steps (the precision stop's shortest) and 1.5e6 (the
committed length) from there read against the late value (from 5e6 steps after the tilt
to the end), in units of the two errors combined. Writes creep_watch.csv; each window is
analysed as validation/ageing.py analyses it (windows of 5e5 read from its ageing.csv
when it is there).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd
from ageing import HERE, Trajectory, ageing_point  # validation/ageing.py, beside this script

from lammps_heap.engine.steady import creep_settled

READING = "lambda_below_h"
MIN_TRANSIENT = 1_500_000  # the detector's minimum (protocol.transient_steps)
CREEP_WINDOWS = (500_000, 1_000_000)
MAX_Z = (0.5, 1.0, 2.0)
AVERAGES = (500_000, 1_500_000)
LATE_FROM = 5_000_000


def decision(table: pd.DataFrame, tilt: int, width: int, max_z: float) -> tuple[int, float]:
    """(the step where the creep watch lets the window start, the deciding z), from the
    windows of ``width`` steps after the tilt (one row each, in order); -1 if never."""
    rows = table.sort_values("first_step").reset_index(drop=True)
    for k in range(1, len(rows)):
        end = int(rows.loc[k, "last_step"])
        if end - tilt < max(2 * width, MIN_TRANSIENT):
            continue
        pair = [(rows.loc[i, READING], rows.loc[i, f"{READING}_err"]) for i in (k - 1, k)]
        pair = [None if not math.isfinite(v) else (v, e) for v, e in pair]
        windows = ((int(rows.loc[k - 1, "first_step"]), end - width), (end - width, end))
        check = creep_settled(windows, pair[0], pair[1], max_z)
        if check.settled:
            return end, check.z
    return -1, math.nan


def replay(run_dir: Path, ageing_csv: Path | None) -> pd.DataFrame:
    rows = []
    with Trajectory(run_dir) as run:
        late = run.measure(run.tilt + LATE_FROM, run.last)
        measured: dict[tuple[int, int], dict] = {}

        def measure(lo: int, hi: int) -> dict:
            if (lo, hi) not in measured:
                measured[(lo, hi)] = run.measure(lo, hi)
            return measured[(lo, hi)]

        for width in CREEP_WINDOWS:
            if width == 500_000 and ageing_csv is not None and ageing_csv.exists():
                table = pd.read_csv(ageing_csv)
            else:
                table = pd.DataFrame([measure(lo, lo + width) for lo in
                                      range(run.tilt, run.last - width + 1, width)])  # fmt: skip
            for max_z in MAX_Z:
                start, z = decision(table, run.tilt, width, max_z)
                for average in AVERAGES:
                    row = {"watch_steps": width, "max_z": max_z, "average": average,
                           "window_start_after_tilt": start - run.tilt if start > 0 else -1,
                           "deciding_z": z}  # fmt: skip
                    if start > 0 and start + average <= run.last:
                        got = measure(start, start + average)
                        err = math.hypot(got[f"{READING}_err"], late[f"{READING}_err"])
                        row.update({
                            READING: got[READING], f"{READING}_err": got[f"{READING}_err"],
                            "h": got["h"], "h_err": got["h_err"],
                            f"{READING}_late": late[READING],
                            f"{READING}_late_err": late[f"{READING}_err"],
                            "off_sigma": (got[READING] - late[READING]) / err,
                            "overlaps_late": start + average > run.tilt + LATE_FROM,
                            "steps_vs_committed": (run.config.protocol.settle_steps
                                                   + start - run.tilt + average) / 3.6e6,
                        })  # fmt: skip
                    rows.append(row)
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "ageing")
    args = parser.parse_args(argv)
    run_dir = args.run_dir or ageing_point()
    if run_dir is None:
        print("no ageing point in validation/store/ageing: run its sweep", file=sys.stderr)
        return 2
    table = replay(run_dir, args.out / "ageing.csv")
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "creep_watch.csv", index=False, float_format="%.6g")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
